//! Clip planes, the crop box and gradient specular on phantoms, rendered on
//! the GPU (lavapipe): what is cut away is gone from the image and from the
//! shadows; highlights sit where the light says, only on surfaces.

mod common;

use common::render::{bone_white, draw, luminance, pixel_of, plate_darkening, shadow_moments, top_view};
use glam::{DVec2, DVec3};
use penumbra::frame::{FrameParams, FramePlan, Mode};
use penumbra::geometry::{ClipPlane, Clipping, CropBox, CropSpace};
use penumbra::phantom::{ShadowScene, UltrasoundScene};
use penumbra::transfer::{ColourPoint, OpacityPoint, TransferFunction};
use penumbra::volume::Volume;

const SIZE: (u32, u32) = (160, 160);
const DIMS: [usize; 3] = [64, 64, 64];

/// The sphere alone: no plate, no rod.
fn sphere_only() -> (ShadowScene, Volume) {
    let s = ShadowScene { rod_radius_mm: 0.0, plate_half_size_mm: DVec3::ZERO, ..Default::default() };
    (s, s.generate(DIMS))
}

fn clipped(mut p: FrameParams, planes: &[ClipPlane]) -> FrameParams {
    p.clipping = Clipping::default();
    for &plane in planes {
        p.clipping.push(plane);
    }
    p
}

fn lit_pixels(img: &image::RgbaImage) -> usize {
    (0..img.height())
        .flat_map(|y| (0..img.width()).map(move |x| (x, y)))
        .filter(|&(x, y)| luminance(img, x, y) > 0.03)
        .count()
}

/// The sphere's radius on screen, in pixels.
fn sphere_radius_px(s: &ShadowScene, v: &Volume, p: &FrameParams) -> f64 {
    s.sphere_radius_mm * FramePlan::for_volume(v, p).view.pixels_per_mm(1.0)
}

#[test]
fn a_plane_through_the_sphere_removes_half_of_it_in_every_mode() {
    let (s, v) = sphere_only();
    let cut = ClipPlane::new(s.sphere_centre_mm, DVec3::X);
    for mode in Mode::ALL {
        let p = top_view(mode, SIZE);
        let whole = lit_pixels(&draw(&v, &bone_white(), &p));
        let half = lit_pixels(&draw(&v, &bone_white(), &clipped(p, &[cut])));
        // The disc has πR² pixels; the cut line crosses 2R of them, each of
        // which may fall either way, so the half may be off by 2R pixels.
        let r = sphere_radius_px(&s, &v, &p);
        let tolerance = 2.0 * r / whole as f64;
        let ratio = half as f64 / whole as f64;
        assert!(
            (whole as f64 - std::f64::consts::PI * r * r).abs() < 4.0 * r,
            "{mode}: the whole sphere covers {whole} px, a disc of radius {r:.1} px"
        );
        assert!((ratio - 0.5).abs() <= tolerance, "{mode}: {half} of {whole} px kept ({ratio:.3}, ±{tolerance:.3})");
    }
}

#[test]
fn the_kept_side_follows_the_normal_and_flip() {
    let (s, v) = sphere_only();
    let p = top_view(Mode::Slicing, SIZE);
    let plan = FramePlan::for_volume(&v, &p);
    let centre = pixel_of(&plan, s.sphere_centre_mm);
    let plus_x = pixel_of(&plan, s.sphere_centre_mm + DVec3::X * s.sphere_radius_mm * 0.5);
    let minus_x = pixel_of(&plan, s.sphere_centre_mm - DVec3::X * s.sphere_radius_mm * 0.5);
    let lum = |img: &image::RgbaImage, px: DVec2| luminance(img, px.x as u32, px.y as u32);
    let mut plane = ClipPlane::new(s.sphere_centre_mm, DVec3::X);
    let keep_plus = draw(&v, &bone_white(), &clipped(p, &[plane]));
    plane.flip = true;
    let keep_minus = draw(&v, &bone_white(), &clipped(p, &[plane]));
    plane.enabled = false;
    let disabled = draw(&v, &bone_white(), &clipped(p, &[plane]));
    assert!(lum(&keep_plus, plus_x) > 0.5 && lum(&keep_plus, minus_x) < 0.03, "normal +x keeps +x (at {centre})");
    assert!(lum(&keep_minus, minus_x) > 0.5 && lum(&keep_minus, plus_x) < 0.03, "flip keeps −x");
    assert!(lum(&disabled, minus_x) > 0.5 && lum(&disabled, plus_x) > 0.5, "a disabled plane cuts nothing");
}

#[test]
fn crop_boxes_in_index_and_patient_space_cut_where_they_say() {
    let (s, v) = sphere_only();
    let p = top_view(Mode::Slicing, SIZE);
    let whole = lit_pixels(&draw(&v, &bone_white(), &p));
    // Voxel centres sit at −63 + 2i mm: cells 0..=27 end at x = −8 mm, the
    // sphere's centre; the same box in patient mm must cut the same.
    let boundary_index = ((s.sphere_centre_mm.x + 63.0) / 2.0 - 0.5).round();
    let index = CropBox { min: DVec3::ZERO, max: DVec3::new(boundary_index, 63.0, 63.0), space: CropSpace::Index };
    let patient = CropBox {
        min: DVec3::splat(-64.0),
        max: DVec3::new(s.sphere_centre_mm.x, 64.0, 64.0),
        space: CropSpace::Patient,
    };
    let r = sphere_radius_px(&s, &v, &p);
    let mut images = Vec::new();
    for crop in [index, patient] {
        let params = FrameParams { clipping: Clipping { crop: Some(crop), ..Default::default() }, ..p };
        let img = draw(&v, &bone_white(), &params);
        let ratio = lit_pixels(&img) as f64 / whole as f64;
        assert!((ratio - 0.5).abs() <= 2.0 * r / whole as f64, "{:?} crop keeps {ratio:.3} of the sphere", crop.space);
        images.push(img);
    }
    let d = common::render::difference(&images[0], &images[1]);
    assert!(d.max <= 2, "index and patient crops of the same box differ by up to {} levels", d.max);
}

#[test]
fn a_clipped_away_sphere_casts_no_shadow() {
    let s = ShadowScene { rod_radius_mm: 0.0, ..Default::default() };
    let v = s.generate(DIMS);
    let empty = ShadowScene { sphere_radius_mm: 0.0, ..s }.generate(DIMS);
    let mut p = top_view(Mode::Mdos, SIZE);
    p.light.aperture_rad = 20f64.to_radians();
    let plain = draw(&empty, &bone_white(), &p);
    let plan = FramePlan::for_volume(&v, &p);
    let sphere = (pixel_of(&plan, s.sphere_centre_mm), sphere_radius_px(&s, &v, &p) + 3.0);
    let (_, _, shadow) = shadow_moments(&plate_darkening(&draw(&v, &bone_white(), &p), &plain, &[sphere]), 0.1)
        .expect("the unclipped sphere shadows the plate");
    assert!(shadow > 50.0, "a visible shadow to remove: {shadow:.1}");

    // Keep everything below a plane between the plate and the sphere: the
    // plate stays in view, lit from the same light, and nothing falls on it.
    let below = ClipPlane::new(DVec3::new(0.0, 0.0, s.plate_top_z_mm() + 10.0), -DVec3::Z);
    let img = draw(&v, &bone_white(), &clipped(p, &[below]));
    let left = shadow_moments(&plate_darkening(&img, &plain, &[]), 0.02).map_or(0.0, |m| m.2);
    assert!(left < 0.02 * shadow, "darkening left on the plate: {left:.2} (was {shadow:.1})");
    let unclipped_plate = plain.pixels().filter(|px| px[0] > 128).count();
    assert_eq!(img.pixels().filter(|px| px[0] > 128).count(), unclipped_plate, "the plate itself is untouched");
}

/// Gradient specular's contribution: luminance with it on minus without any
/// specular term (in phong and raycast the coefficient alone would add an
/// unweighted one).
fn highlight(volume: &Volume, tf: &TransferFunction, p: &FrameParams) -> (image::RgbaImage, Vec<(f64, DVec2)>) {
    let on = draw(volume, tf, &FrameParams { gradient_specular: true, ..*p });
    let mut matte = FrameParams { gradient_specular: false, ..*p };
    matte.shading.specular = 0.0;
    let off = draw(volume, tf, &matte);
    let mut out = Vec::new();
    for y in 0..on.height() {
        for x in 0..on.width() {
            let d = luminance(&on, x, y) - luminance(&off, x, y);
            out.push((d, DVec2::new(x as f64 + 0.5, y as f64 + 0.5)));
        }
    }
    (off, out)
}

/// A mid-grey bone: a white one is already at full brightness where it
/// faces the eye, so a highlight added there would saturate unseen.
/// Mid-grey bone: a highlight on it shows instead of saturating.
fn grey_bone() -> TransferFunction {
    common::render::bone_of(0.55)
}

fn specular_view(mode: Mode, rotation_deg: f64) -> FrameParams {
    let mut p = top_view(mode, SIZE);
    p.shading.specular = 0.8;
    p.shading.specular_power = 24.0;
    p.light.rotation_rad = rotation_deg.to_radians();
    p
}

#[test]
fn the_highlight_sits_towards_the_light_and_turns_with_it() {
    let (s, v) = sphere_only();
    for mode in [Mode::Mdos, Mode::Phong, Mode::Raycast] {
        for rotation in [135.0f64, 315.0, 45.0] {
            let p = specular_view(mode, rotation);
            let (_, diff) = highlight(&v, &grey_bone(), &p);
            let peak = diff.iter().map(|d| d.0).fold(0.0, f64::max);
            let (c, _, _) = shadow_moments(&diff, 0.5 * peak).expect("a highlight");
            let plan = FramePlan::for_volume(&v, &p);
            let centre = pixel_of(&plan, s.sphere_centre_mm);
            let r = sphere_radius_px(&s, &v, &p);
            let offset = DVec2::new(c.x - centre.x, centre.y - c.y);
            let angle = offset.y.atan2(offset.x).to_degrees().rem_euclid(360.0);
            let off_by = (angle - rotation).rem_euclid(360.0).min((rotation - angle).rem_euclid(360.0));
            // The half vector lies half way between eye and light (tilt 37°):
            // the brightest normal is ~18° off the view axis, R·sin 18° ≈ 0.3 R out.
            assert!(peak > 0.25, "{mode} light at {rotation}°: highlight peak {peak:.3}");
            assert!(off_by < 25.0, "{mode} light at {rotation}°: highlight at {angle:.0}°");
            assert!(
                (0.12..0.55).contains(&(offset.length() / r)),
                "{mode} light at {rotation}°: highlight {:.2} R from the centre",
                offset.length() / r
            );
        }
    }
}

#[test]
fn with_gradient_specular_off_mdos_has_no_specular_term() {
    let (_, v) = sphere_only();
    let p = specular_view(Mode::Mdos, 135.0);
    let off = draw(&v, &grey_bone(), &p);
    let no_coefficient = draw(&v, &grey_bone(), &FrameParams { shading: Default::default(), ..p });
    assert_eq!(common::render::difference(&off, &no_coefficient).max, 0, "the coefficient acts only when on");
    let (_, diff) = highlight(&v, &grey_bone(), &p);
    assert!(diff.iter().any(|d| d.0 > 0.25), "and it does act when on");
}

/// Opaque grey soft tissue: the ball around the scene is a solid.
fn opaque_tissue() -> TransferFunction {
    TransferFunction::new(
        vec![ColourPoint::new(-1000.0, [0.7; 3]), ColourPoint::new(2000.0, [0.7; 3])],
        vec![OpacityPoint::new(-500.0, 0.0), OpacityPoint::new(0.0, 1.0)],
    )
}

#[test]
fn homogeneous_regions_stay_matte() {
    let s = ShadowScene::default();
    let v = s.generate(DIMS);
    let p = specular_view(Mode::Mdos, 135.0);
    // The ball's outer surface (tissue against air) shines...
    let (_, surface) = highlight(&v, &opaque_tissue(), &p);
    let surface_peak = surface.iter().map(|d| d.0).fold(0.0, f64::max);
    assert!(surface_peak > 0.15, "the tissue ball's surface gets a highlight: {surface_peak:.3}");
    // ...but its cut face, homogeneous 20 HU, does not.
    let z = 40.0;
    let p = clipped(p, &[ClipPlane::new(DVec3::new(0.0, 0.0, z), -DVec3::Z)]);
    let plan = FramePlan::for_volume(&v, &p);
    let centre = pixel_of(&plan, DVec3::new(0.0, 0.0, z));
    let face_px = 0.8 * (s.tissue_radius_mm.powi(2) - z * z).sqrt() * plan.view.pixels_per_mm(1.0);
    let (off, cut) = highlight(&v, &opaque_tissue(), &p);
    let face: Vec<f64> = cut.iter().filter(|(_, px)| (*px - centre).length() < face_px).map(|d| d.0).collect();
    assert!(face.len() > 1000, "the cut face covers {} px", face.len());
    assert!(luminance(&off, centre.x as u32, centre.y as u32) > 0.2, "the cut face is lit");
    let worst = face.iter().copied().fold(0.0, f64::max);
    assert!(worst <= 1.5 / 255.0, "highlight on the homogeneous cut face: {:.1} levels", worst * 255.0);
}

#[test]
fn ultrasound_speckle_stays_matte() {
    // Tissue speckle only: no cavity or wall behind the face (both surfaces).
    let scene = UltrasoundScene { wall_echo: 1.0, fluid_echo: 1.0, ..Default::default() };
    let v = scene.generate(DIMS);
    let preset = penumbra::preset::find("US Generic", None).expect("built-in");
    let base = FrameParams { width: SIZE.0, height: SIZE.1, ..Default::default() };
    let mut p = preset.apply(base, v.spacing_mm().min_element());
    p.camera.zoom = 1.5;
    p.shading.specular = 0.8;
    // Cut the sector: the face seen is speckle (the sector's own boundary is
    // a real surface, and may shine).
    let face_centre = DVec3::new(0.0, -10.0, 0.0);
    let p = clipped(p, &[ClipPlane::new(face_centre, DVec3::Y)]);
    let plan = FramePlan::for_volume(&v, &p);
    let centre = pixel_of(&plan, face_centre);
    let reach = 10.0 * plan.view.pixels_per_mm(1.0);
    let (off, diff) = highlight(&v, &preset.transfer_function(), &p);
    let mut face: Vec<f64> = diff.iter().filter(|(_, px)| (*px - centre).length() < reach).map(|d| d.0).collect();
    assert!(face.len() > 500, "the speckle face covers {} px", face.len());
    assert!(luminance(&off, centre.x as u32, centre.y as u32) > 0.1, "the speckle face is lit");
    face.sort_by(f64::total_cmp);
    let mean = face.iter().sum::<f64>() / face.len() as f64;
    let p99 = face[face.len() * 99 / 100];
    eprintln!("speckle face: mean {:.2}, 99th percentile {:.2} levels", mean * 255.0, p99 * 255.0);
    assert!(mean < 1.0 / 255.0, "mean highlight on speckle: {:.2} levels", mean * 255.0);

    // The cavity's wall, cut open, is a surface and does shine.
    let scene = UltrasoundScene::default();
    let v = scene.generate(DIMS);
    let p = clipped(p, &[ClipPlane::new(scene.cavity_centre_mm, DVec3::Y)]);
    let (_, wall) = highlight(&v, &preset.transfer_function(), &p);
    let shining = wall.iter().filter(|d| d.0 > 10.0 / 255.0).count();
    eprintln!("cavity wall: {shining} px brighter by over 10 levels");
    assert!(shining > 100, "the cavity wall shines on {shining} px only");
}

#[test]
fn a_plane_through_the_cavity_reveals_its_wall_in_mdos() {
    let scene = UltrasoundScene::default();
    let v = scene.generate(DIMS);
    let preset = penumbra::preset::find("US Generic", None).expect("built-in");
    let base = FrameParams { width: SIZE.0, height: SIZE.1, ..Default::default() };
    let mut p = preset.apply(base, v.spacing_mm().min_element());
    p.camera.zoom = 1.5;
    // The default view looks along +y (from anterior); keep the far half.
    let cut = ClipPlane::new(scene.cavity_centre_mm, DVec3::Y);
    let tf = preset.transfer_function();
    let plan = FramePlan::for_volume(&v, &p);
    let c = scene.cavity_centre_mm;
    let (rx, rz) = (scene.cavity_radii_mm.x, scene.cavity_radii_mm.z);
    // Mean luminance inside the cavity's outline (at half its radii) and on
    // a ring of tissue around it, for one image.
    let regions = |img: &image::RgbaImage| {
        let mut inside = (0.0, 0);
        let mut ring = (0.0, 0);
        for y in 0..img.height() {
            for x in 0..img.width() {
                let px = DVec2::new(x as f64 + 0.5, y as f64 + 0.5);
                let at = |dx: f64, dz: f64| pixel_of(&plan, c + DVec3::new(dx, 0.0, dz));
                // Elliptical radius of px in the cavity's outline.
                let (ex, ez) = (at(rx, 0.0) - at(0.0, 0.0), at(0.0, rz) - at(0.0, 0.0));
                let d = px - at(0.0, 0.0);
                let e = ((d.dot(ex) / ex.length_squared()).powi(2) + (d.dot(ez) / ez.length_squared()).powi(2)).sqrt();
                let l = luminance(img, x, y);
                if e < 0.5 {
                    inside = (inside.0 + l, inside.1 + 1);
                } else if (1.6..2.2).contains(&e) {
                    ring = (ring.0 + l, ring.1 + 1);
                }
            }
        }
        (inside.0 / inside.1 as f64, ring.0 / ring.1 as f64)
    };
    let mdos_whole = regions(&draw(&v, &tf, &p));
    let mdos_cut = regions(&draw(&v, &tf, &clipped(p, &[cut])));
    let slicing_cut = regions(&draw(&v, &tf, &clipped(FrameParams { mode: Mode::Slicing, ..p }, &[cut])));
    eprintln!("inside/ring: mdos whole {mdos_whole:?}, mdos cut {mdos_cut:?}, slicing cut {slicing_cut:?}");
    // The cut opens the cavity: its far wall is in view, not background.
    assert!(mdos_cut.0 > 0.05, "the cavity's far wall is visible: {:.3}", mdos_cut.0);
    // Seen through the cut, the wall lies deep in a concave pocket: MDOS
    // darkens it against the flat cut face around, far more than slicing
    // (which has no occlusion) does.
    let mdos_contrast = mdos_cut.0 / mdos_cut.1;
    let slicing_contrast = slicing_cut.0 / slicing_cut.1;
    assert!(
        mdos_contrast < 0.85 * slicing_contrast,
        "cavity/ring luminance: mdos {mdos_contrast:.3}, slicing {slicing_contrast:.3}"
    );
}
