//! Phantom assertions about the shadows themselves, on the shadow scene
//! seen from above: where the sphere's shadow falls on the plate, how it
//! moves with the light, lengthens with tilt and softens with aperture.
//! Rendered on the GPU (lavapipe), the product path.

mod common;

use common::render::{bone_white, draw, pixel_of, plate_darkening, shadow_moments, top_view};
use glam::{DVec2, DVec3};
use penumbra::frame::{FrameParams, FramePlan, Mode};
use penumbra::phantom::ShadowScene;
use penumbra::volume::Volume;

const SIZE: (u32, u32) = (160, 160);

/// The scene without its rod, so the sphere's is the only shadow.
fn scene() -> (ShadowScene, Volume) {
    let s = ShadowScene { rod_radius_mm: 0.0, ..Default::default() };
    let v = s.generate([64, 64, 64]);
    (s, v)
}

/// The same scene without the sphere: the plate as it looks unshadowed
/// (the model darkens an opaque surface's own interior too).
fn empty_plate() -> Volume {
    ShadowScene { rod_radius_mm: 0.0, sphere_radius_mm: 0.0, ..Default::default() }.generate([64, 64, 64])
}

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
    let (s, v) = scene();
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
    let (s, v) = scene();
    let px_per_mm = FramePlan::for_volume(&v, &params(Mode::Mdos, 0.0, 20.0, 135.0)).view.pixels_per_mm(1.0);
    let height_mm = s.sphere_centre_mm.z - s.plate_top_z_mm();
    let mut last = 0.0;
    for tilt in [15.0f64, 30.0, 45.0] {
        let (offset, _, _) = shadow(Mode::Mdos, tilt, 20.0, 135.0);
        let d = offset.length();
        // The shadow's centre lies at least as far out as the cone axis's.
        let axis = height_mm * tilt.to_radians().tan() * px_per_mm;
        assert!(d > last, "tilt {tilt}°: offset {d:.1} px after {last:.1} px");
        assert!(d > 0.6 * axis, "tilt {tilt}°: offset {d:.1} px, cone axis {axis:.1} px");
        last = d;
    }
}

#[test]
fn plain_slicing_casts_no_shadow() {
    let (s, v) = scene();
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

/// The width over which the shadow's side edge falls from 90 % to 10 % of
/// its full darkness, across the shadow through its centroid (pixels).
fn edge_width(mode: Mode, tilt_deg: f64, aperture_deg: f64) -> f64 {
    let (s, v) = scene();
    // Light from the bottom left: the shadow falls towards the plate's centre.
    let p = params(mode, tilt_deg, aperture_deg, 225.0);
    let shaded = draw(&v, &bone_white(), &p);
    let plain = draw(&empty_plate(), &bone_white(), &p);
    let (centre, radius) = sphere_on_screen(&s, &v, &p);
    let darkening = plate_darkening(&shaded, &plain, &[(centre, radius + 3.0)]);
    let (c, _, _) = shadow_moments(&darkening, 0.1).expect("a shadow");
    let dark_at = |q: DVec2| {
        let (x, y) = (q.x.floor() as u32, q.y.floor() as u32);
        let base = common::render::luminance(&plain, x, y);
        (1.0 - common::render::luminance(&shaded, x, y) / base).max(0.0)
    };
    // Across the shadow: perpendicular to the light's screen direction (225°, y down: (−1, 1)).
    let across = DVec2::new(1.0, 1.0).normalize();
    let core = dark_at(c);
    let mut widths = Vec::new();
    for side in [1.0, -1.0] {
        let profile: Vec<f64> = (0..90).map(|t| dark_at(c + across * side * t as f64 * 0.5)).collect();
        let at = |level: f64| profile.iter().position(|&d| d < level * core).map(|i| i as f64 * 0.5);
        if let (Some(inner), Some(outer)) = (at(0.9), at(0.1)) {
            widths.push(outer - inner);
        }
    }
    assert_eq!(widths.len(), 2, "both edges of the shadow found");
    widths.iter().sum::<f64>() / 2.0
}

#[test]
fn penumbra_widens_with_aperture() {
    let narrow = edge_width(Mode::Mdos, 25.0, 5.0);
    let medium = edge_width(Mode::Mdos, 25.0, 20.0);
    let wide = edge_width(Mode::Mdos, 25.0, 40.0);
    eprintln!("penumbra 90–10 % widths: {narrow:.1}, {medium:.1}, {wide:.1} px at 5°, 20°, 40°");
    assert!(narrow < medium && medium < wide, "edge widths {narrow:.1}, {medium:.1}, {wide:.1} px at 5°, 20°, 40°");
}
