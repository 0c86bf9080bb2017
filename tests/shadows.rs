//! Phantom assertions about the shadows themselves, on the shadow scene
//! seen from above: where the sphere's shadow falls on the plate, how it
//! moves with the light, lengthens with tilt and softens with aperture.
//! Rendered on the GPU (lavapipe), the product path.

mod common;

use common::render::{
    bone_white, draw, empty_plate, pixel_of, plate_darkening, shadow_moments, sphere_over_plate, top_view,
};
use glam::{DVec2, DVec3};
use penumbra::frame::{FrameParams, FramePlan, Mode};
use penumbra::oracle::measure::{Darkening, Shadow};
use penumbra::phantom::ShadowScene;
use penumbra::volume::Volume;

const SIZE: (u32, u32) = (160, 160);

fn params(mode: Mode, tilt_deg: f64, aperture_deg: f64, rotation_deg: f64) -> FrameParams {
    let mut p = top_view(mode, SIZE);
    p.light.tilt_rad = tilt_deg.to_radians();
    p.light.aperture_rad = aperture_deg.to_radians();
    p.light.rotation_rad = rotation_deg.to_radians();
    p
}

/// The sphere's centre and radius on screen.
fn sphere_on_screen(s: &ShadowScene, v: &Volume, p: &FrameParams) -> (DVec2, f64) {
    let plan = FramePlan::for_volume(v, p);
    let centre = pixel_of(&plan, s.sphere_centre_mm);
    let radius = s.sphere_radius_mm * plan.view.pixels_per_mm(1.0);
    (centre, radius)
}

/// The shadow's centroid relative to the sphere (screen, y up), its RMS
/// radius and total darkening, against the same render without the sphere.
fn shadow(mode: Mode, tilt_deg: f64, aperture_deg: f64, rotation_deg: f64) -> (DVec2, f64, f64) {
    let (s, v) = sphere_over_plate();
    let p = params(mode, tilt_deg, aperture_deg, rotation_deg);
    let shaded = draw(&v, &bone_white(), &p);
    let plain = draw(&empty_plate(), &bone_white(), &p);
    let (centre, radius) = sphere_on_screen(&s, &v, &p);
    let darkening = plate_darkening(&shaded, &plain, &[(centre, radius + 3.0)]);
    let (c, spread, total) =
        shadow_moments(&darkening, 0.1).unwrap_or_else(|| panic!("{mode}: no shadow on the plate"));
    (DVec2::new(c.x - centre.x, centre.y - c.y), spread, total)
}

fn angle_deg(v: DVec2) -> f64 {
    v.y.atan2(v.x).to_degrees().rem_euclid(360.0)
}

fn angle_between(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(360.0);
    d.min(360.0 - d)
}

#[test]
fn shadow_falls_away_from_the_light_and_turns_with_it() {
    for rotation in [135.0, 225.0, 315.0] {
        let (offset, _, total) = shadow(Mode::Mdos, 37.0, 20.0, rotation);
        let expected = (rotation + 180.0) % 360.0;
        let got = angle_deg(offset);
        assert!(angle_between(got, expected) < 20.0, "light at {rotation}°: shadow at {got:.1}°, expected {expected}°");
        assert!(offset.length() > 15.0 && total > 50.0, "a visible, displaced shadow: {offset} {total}");
    }
}

#[test]
fn offset_grows_with_tilt() {
    let mut last = 0.0;
    for tilt in [15.0f64, 30.0, 45.0] {
        let (offset, _, _) = shadow(Mode::Mdos, tilt, 20.0, 135.0);
        assert!(offset.length() > last + 5.0, "tilt {tilt}°: offset {:.1} px after {last:.1} px", offset.length());
        last = offset.length();
    }
}

#[test]
fn plain_slicing_casts_no_shadow() {
    let (s, v) = sphere_over_plate();
    let p = params(Mode::Slicing, 37.0, 20.0, 135.0);
    let img = draw(&v, &bone_white(), &p);
    let plan = FramePlan::for_volume(&v, &p);
    // Where MDOS puts the shadow, and its mirror image across the sphere.
    let to_light = p.light.resolve(plan.view.view_from_world).direction_in_view;
    let world_to_light = plan.view.view_from_world.inverse().transform_vector3(to_light);
    let shadow = s.shadow_on_plate(s.sphere_centre_mm, world_to_light).unwrap();
    let mirror = 2.0 * s.sphere_centre_mm - shadow;
    let mirror = DVec3::new(mirror.x, mirror.y, shadow.z);
    let lum = |w: DVec3| {
        let px = pixel_of(&plan, w);
        common::render::luminance(&img, px.x as u32, px.y as u32)
    };
    let (a, b) = (lum(shadow), lum(mirror));
    assert!(a > 0.5 && (a - b).abs() < 0.02, "plate {a:.3} where the shadow would be, {b:.3} opposite");
    let mdos = draw(&v, &bone_white(), &FrameParams { mode: Mode::Mdos, ..p });
    let px = pixel_of(&plan, shadow);
    assert!(common::render::luminance(&mdos, px.x as u32, px.y as u32) < 0.8 * a, "MDOS darkens the same spot");
}

#[test]
fn headlight_shadow_falls_straight_behind() {
    // DOS is MDOS with the light at the eye: any darkening around the
    // sphere is a symmetric halo about its centre.
    let (offset, _, _) = shadow(Mode::Dos, 0.0, 30.0, 135.0);
    assert!(offset.length() < 2.0, "DOS darkening centred on the sphere, off by {offset}");
}

/// The width over which the shadow's side edge falls from 80 % to 20 % of
/// its core's darkness, across the shadow through its centroid (pixels),
/// the light at `rotation_deg`.
fn edge_width(tilt_deg: f64, aperture_deg: f64, rotation_deg: f64) -> f64 {
    let (s, v) = sphere_over_plate();
    let p = params(Mode::Mdos, tilt_deg, aperture_deg, rotation_deg);
    let shaded = draw(&v, &bone_white(), &p);
    let plain = draw(&empty_plate(), &bone_white(), &p);
    let (centre, radius) = sphere_on_screen(&s, &v, &p);
    let darkening = Darkening::of(&shaded, &plain, (centre, radius + 3.0));
    let r = rotation_deg.to_radians();
    let across = DVec2::new(r.sin(), r.cos()); // perpendicular to the light on screen (y down)
    Shadow::measure(&darkening, across).expect("a shadow with both edges").edge_width_px
}

/// The geometry makes a penumbra ∝ tan θ: 30° against 3° is 11×; the
/// blur's own floor (a pixel or two of resampling and the voxels' edge)
/// leaves less, but at least twice.
#[test]
fn penumbra_widens_with_aperture() {
    let widths: Vec<f64> = [3.0, 10.0, 20.0, 30.0].iter().map(|a| edge_width(25.0, *a, 225.0)).collect();
    eprintln!("penumbra 80–20 % widths: {widths:.1?} px at 3°, 10°, 20°, 30°");
    assert!(widths.windows(2).all(|w| w[0] < w[1]), "widths {widths:.1?} grow with the aperture");
    assert!(widths[3] >= 2.0 * widths[0], "30° {:.1} px against 3° {:.1} px", widths[3], widths[0]);
}

/// The penumbra's width does not depend on where the light comes from on
/// screen (resampling the buffer each slice made it sharpen at 0/90/180°).
#[test]
fn softness_does_not_turn_with_the_light() {
    let widths: Vec<f64> = [225.0, 180.0, 270.0, 200.0].iter().map(|r| edge_width(30.0, 20.0, *r)).collect();
    let (lo, hi) = widths.iter().fold((f64::INFINITY, 0.0f64), |(a, b), w| (a.min(*w), b.max(*w)));
    assert!(hi / lo < 1.12, "edge widths {widths:.2?} px at rotations 225°, 180°, 270°, 200°");
}

/// A light whose cone grazes the view plane (37° about a 52.5° tilt reach
/// 89.5°) keeps a clear shadow.
#[test]
fn grazing_light_keeps_its_shadow() {
    let (_, _, total) = shadow(Mode::Mdos, 52.5, 37.0, 135.0);
    assert!(total > 50.0, "the shadow at the grazing limit has total darkening {total:.1}");
}
