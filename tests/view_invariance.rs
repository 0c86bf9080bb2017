//! What is on screen is shadowed the same whatever else is: a view zoomed
//! into or panned across the shadow scene shows the whole view's pixels
//! there, also where the occluder itself lies off screen — the occlusion
//! is carried over a canvas wider than the view (`FramePlan::canvas`).
//! Rendered on the GPU (lavapipe), the product path.

mod common;

use common::render::{
    bone_white, difference, draw, empty_plate, pixel_of, plate_darkening, shadow_moments, sphere_over_plate, top_view,
    write_diff,
};
use glam::DVec2;
use penumbra::frame::{FrameParams, FramePlan, Mode};
use penumbra::geometry::Camera;
use penumbra::phantom::ShadowScene;
use penumbra::volume::Volume;

const WHOLE: (u32, u32) = (160, 160);

/// The whole view: the plate from above, the light tilted 45°.
fn whole(mode: Mode, rotation_deg: f64) -> FrameParams {
    let mut p = top_view(mode, WHOLE);
    p.light.tilt_rad = 45f64.to_radians();
    p.light.aperture_rad = 10f64.to_radians();
    p.light.rotation_rad = rotation_deg.to_radians();
    p
}

/// The orthographic view of the part `[x0, y0, width, height]` of
/// `whole`'s image: the same pixel size, centred on the part (pan is a
/// share of the view's height, and the zoom fits the smaller extent).
fn part_of(whole: &FrameParams, [x0, y0, w, h]: [u32; 4]) -> FrameParams {
    assert_eq!(whole.camera.pan, DVec2::ZERO);
    let fit = |w: u32, h: u32| h as f64 * (w as f64 / h as f64).min(1.0);
    let zoom = whole.camera.zoom * fit(whole.width, whole.height) / fit(w, h);
    let offset = DVec2::new(
        x0 as f64 + w as f64 / 2.0 - whole.width as f64 / 2.0,
        whole.height as f64 / 2.0 - (y0 as f64 + h as f64 / 2.0),
    );
    let camera = Camera { zoom, pan: offset / (h as f64 / 2.0), ..whole.camera };
    FrameParams { width: w, height: h, camera, ..*whole }
}

fn crop(image: &image::RgbaImage, [x0, y0, w, h]: [u32; 4]) -> image::RgbaImage {
    image::imageops::crop_imm(image, x0, y0, w, h).to_image()
}

/// The sphere's disc on the whole view, and its shadow's centroid there.
fn sphere_and_shadow(s: &ShadowScene, v: &Volume, p: &FrameParams, image: &image::RgbaImage) -> (DVec2, f64, DVec2) {
    let plan = FramePlan::for_volume(v, p);
    let centre = pixel_of(&plan, s.sphere_centre_mm);
    let radius = s.sphere_radius_mm * plan.view.pixels_per_mm(1.0);
    let plain = draw(&empty_plate(), &bone_white(), p);
    let darkening = plate_darkening(image, &plain, &[(centre, radius + 3.0)]);
    let (shadow, _, _) = shadow_moments(&darkening, 0.1).expect("a shadow on the whole view");
    (centre, radius, shadow)
}

/// Whether the disc (centre, radius) and the rectangle share a pixel.
fn overlaps(centre: DVec2, radius: f64, [x0, y0, w, h]: [u32; 4]) -> bool {
    let nearest = centre.clamp(DVec2::new(x0 as f64, y0 as f64), DVec2::new((x0 + w) as f64, (y0 + h) as f64));
    nearest.distance(centre) < radius
}

fn assert_same(name: &str, part: &image::RgbaImage, expected: &image::RgbaImage) {
    let d = difference(part, expected);
    eprintln!("{name}: mean {:.3}, p99.9 {:.1}, max {} levels", d.mean, d.p999, d.max);
    if d.mean > 0.1 || d.p999 > 2.0 {
        let path = write_diff(name, part, expected);
        panic!(
            "{name}: differs from the whole view's pixels by mean {:.3}, p99.9 {}; see {}",
            d.mean,
            d.p999,
            path.display()
        );
    }
}

/// Zoomed in on the shadow, the sphere that casts it off screen.
#[test]
fn a_zoomed_view_keeps_the_shadow_of_an_occluder_off_screen() {
    let (s, v) = sphere_over_plate();
    let tf = bone_white();
    let params = whole(Mode::Mdos, 180.0);
    let image = draw(&v, &tf, &params);
    let (sphere, radius, shadow) = sphere_and_shadow(&s, &v, &params, &image);
    // A 48-pixel square around the shadow, moved away from the sphere.
    let away = (shadow - sphere).normalize() * 14.0;
    let corner = (shadow + away - DVec2::splat(24.0)).round();
    let part = [corner.x as u32, corner.y as u32, 48, 48];
    assert!(!overlaps(sphere, radius, part), "sphere {sphere} r {radius:.1} lies in the part {part:?}");
    let zoomed = part_of(&params, part);
    let seen = draw(&v, &tf, &zoomed);
    // What the test is about: there is a shadow to keep.
    let unshadowed = draw(&empty_plate(), &tf, &zoomed);
    let shadow_levels = difference(&seen, &unshadowed).mean;
    assert!(shadow_levels > 5.0, "the zoomed view shows no shadow (mean {shadow_levels:.2} levels)");
    assert_same("zoomed_shadow", &seen, &crop(&image, part));
}

/// Two views side by side, the sphere in one and most of its shadow in the
/// other, make up the whole view across their common edge.
#[test]
fn back_to_back_views_make_up_the_whole() {
    let (s, v) = sphere_over_plate();
    let tf = bone_white();
    for mode in [Mode::Mdos, Mode::Dos] {
        let params = whole(mode, 180.0);
        let image = draw(&v, &tf, &params);
        let plan = FramePlan::for_volume(&v, &params);
        let sphere = pixel_of(&plan, s.sphere_centre_mm);
        let radius = s.sphere_radius_mm * plan.view.pixels_per_mm(1.0);
        let edge = (sphere.x + radius).ceil() as u32 + 1;
        let (left, right) = ([0, 0, edge, WHOLE.1], [edge, 0, WHOLE.0 - edge, WHOLE.1]);
        assert!(!overlaps(sphere, radius, right), "the sphere reaches the right part");
        if mode == Mode::Mdos {
            let (_, _, shadow) = sphere_and_shadow(&s, &v, &params, &image);
            assert!(shadow.x > edge as f64, "the shadow's centroid {shadow} is left of the edge {edge}");
        }
        for (name, part) in [("left", left), ("right", right)] {
            let seen = draw(&v, &tf, &part_of(&params, part));
            assert_same(&format!("{mode}_{name}_part"), &seen, &crop(&image, part));
        }
    }
}
