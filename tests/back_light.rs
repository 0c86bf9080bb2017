//! The light anywhere on the sphere: lights behind the volume (tilts past
//! 90°) are carried back to front, and a cone reaching past the view plane
//! is lit from both sides — back and rim light, continuous across 90°.
//! Drawn by the CPU renderer (the GPU's agreement is in
//! tests/render_gpu_vs_cpu.rs): grazing lights are the slowest frames on a
//! software rasteriser.

mod common;

use common::render::{bone_white, cpu, empty_plate, luminance, pixel_of};
use glam::{DAffine3, DVec2, DVec3};
use penumbra::frame::{FrameParams, FramePlan, Mode};
use penumbra::geometry::Camera;
use penumbra::phantom::{PhantomKind, ShadowScene};
use penumbra::transfer::{ColourPoint, OpacityPoint, TransferFunction};
use penumbra::volume::{Volume, VoxelData};

fn lit(tilt_deg: f64, rotation_deg: f64, elevation_deg: f64, size: (u32, u32)) -> FrameParams {
    let mut p = FrameParams {
        width: size.0,
        height: size.1,
        camera: Camera { elevation_rad: elevation_deg.to_radians(), zoom: 1.6, ..Default::default() },
        ..Default::default()
    };
    p.light.tilt_rad = tilt_deg.to_radians();
    p.light.rotation_rad = rotation_deg.to_radians();
    p
}

/// The sphere's centre and radius on screen (pixels).
fn sphere_on_screen(s: &ShadowScene, v: &Volume, p: &FrameParams) -> (DVec2, f64) {
    let plan = FramePlan::for_volume(v, p);
    (pixel_of(&plan, s.sphere_centre_mm), s.sphere_radius_mm * plan.view.pixels_per_mm(1.0))
}

/// Mean luminance of the sphere's pixels at `lo..hi` of its radius from its
/// centre, within 35° of screen direction `towards` (y up) when given.
fn sphere_luminance(img: &image::RgbaImage, (c, r): (DVec2, f64), lo: f64, hi: f64, towards: Option<DVec2>) -> f64 {
    let (mut sum, mut n) = (0.0, 0);
    for y in 0..img.height() {
        for x in 0..img.width() {
            let d = DVec2::new(x as f64 + 0.5 - c.x, c.y - (y as f64 + 0.5));
            let k = d.length() / r;
            let within = towards.is_none_or(|t| d.normalize_or_zero().dot(t.normalize()) > 35f64.to_radians().cos());
            if (lo..hi).contains(&k) && within {
                sum += luminance(img, x, y);
                n += 1;
            }
        }
    }
    assert!(n > 10, "{n} pixels at {lo}–{hi} of the sphere's radius");
    sum / n as f64
}

/// Seen from the front, a light behind the sphere leaves its visible face
/// darker than a front light does, and its rim towards the light brighter
/// than its centre (rim light).
#[test]
fn a_back_light_darkens_the_sphere_and_lights_its_rim() {
    let s = ShadowScene::default();
    let v = s.generate([64, 64, 64]);
    let tf = bone_white();
    let front = lit(25.0, 135.0, 0.0, (128, 128));
    let back = lit(150.0, 135.0, 0.0, (128, 128));
    let sphere = sphere_on_screen(&s, &v, &front);
    let (front_img, back_img) = (cpu(&v, &tf, &front), cpu(&v, &tf, &back));
    let face = |img| sphere_luminance(img, sphere, 0.0, 0.6, None);
    let (f, b) = (face(&front_img), face(&back_img));
    assert!(b < 0.6 * f, "the visible face: {b:.3} lit from behind, {f:.3} from the front");
    // Towards the light on screen: up and to the left.
    let towards = DVec2::new(-1.0, 1.0);
    let rim = sphere_luminance(&back_img, sphere, 0.75, 0.97, Some(towards));
    let centre = sphere_luminance(&back_img, sphere, 0.0, 0.4, None);
    assert!(rim > 1.5 * centre, "lit from behind, the rim towards the light {rim:.3}, the centre {centre:.3}");
}

/// Seen from above at 30°, a light behind and above the sphere (tilt 120°
/// towards the top of the screen: 30° above the horizon, from behind)
/// throws its shadow onto the plate's visible top between the sphere and
/// the viewer, where a light from the front and above puts none. (At tilt
/// 150° that light would be level with the plate, which then sees it only
/// through the upper half of its cone, and the sphere's shadow would fall
/// beyond the plate's front edge.)
#[test]
fn a_back_light_from_above_shadows_the_plate_in_front_of_the_sphere() {
    let s = ShadowScene { rod_radius_mm: 0.0, ..Default::default() };
    let v = s.generate([64, 64, 64]);
    let tf = bone_white();
    // Points of the plate's top nearer the viewer (anterior, −y) than the
    // sphere by 1.5 to 2.5 radii, under it across.
    let r = s.sphere_radius_mm;
    let c = s.sphere_centre_mm;
    let before: Vec<DVec3> = (0..5)
        .flat_map(|i| (0..5).map(move |j| (i, j)))
        .map(|(i, j)| {
            DVec3::new(c.x + (i as f64 - 2.0) * 0.2 * r, c.y - (1.5 + 0.25 * j as f64) * r, s.plate_top_z_mm())
        })
        .collect();
    let darkening = |tilt_deg: f64| {
        let p = lit(tilt_deg, 90.0, 30.0, (128, 128));
        let (shaded, plain) = (cpu(&v, &tf, &p), cpu(&empty_plate(), &tf, &p));
        let plan = FramePlan::for_volume(&v, &p);
        let dark = before.iter().map(|w| {
            let px = pixel_of(&plan, *w);
            let (x, y) = (px.x as u32, px.y as u32);
            let base = luminance(&plain, x, y);
            assert!(base > 0.005, "tilt {tilt_deg}°: the plate is not seen at {w}");
            (1.0 - luminance(&shaded, x, y) / base).max(0.0)
        });
        dark.sum::<f64>() / before.len() as f64
    };
    let (back, front) = (darkening(120.0), darkening(25.0));
    eprintln!("the plate before the sphere darkened {back:.3} lit from behind, {front:.3} from the front");
    assert!(back > 0.1, "lit from behind, the sphere's shadow lies before it: darkening {back:.3}");
    assert!(front < 0.05, "lit from the front, none does: darkening {front:.3}");
}

/// A black slab between a lit layer and a light straight behind them: the
/// layer gets less light the more opaque the slab, and a light from the
/// front does not see the slab at all.
#[test]
fn a_slab_before_a_back_light_transmits_less_as_its_opacity_rises() {
    // Along y (the anterior view's depth, nearer first): a thin layer at
    // 200, then the slab at 100, both across the whole view.
    let n = 32;
    let voxels: Vec<i16> = (0..n * n * n)
        .map(|i| match (i / n) % n {
            6..=9 => 200,
            14..=23 => 100,
            _ => 0,
        })
        .collect();
    let v = Volume::new([n, n, n], VoxelData::I16(voxels), DAffine3::from_scale(DVec3::splat(2.0))).expect("volume");
    let layer_seen = |slab_alpha: f64, tilt_deg: f64| {
        let tf = TransferFunction::new(
            vec![ColourPoint::new(0.0, [0.0; 3]), ColourPoint::new(150.0, [0.0; 3]), ColourPoint::new(160.0, [1.0; 3])],
            vec![
                OpacityPoint::new(0.0, 0.0),
                OpacityPoint::new(60.0, 0.0),
                OpacityPoint::new(100.0, slab_alpha),
                OpacityPoint::new(140.0, 0.0),
                OpacityPoint::new(180.0, 0.0),
                OpacityPoint::new(200.0, 0.4),
            ],
        );
        let mut p = lit(tilt_deg, 90.0, 0.0, (48, 48));
        p.camera.zoom = 3.0; // inside the slab's extent: its edges out of view
        p.light.aperture_rad = 20f64.to_radians();
        let img = cpu(&v, &tf, &p);
        (0..48).flat_map(|y| (0..48).map(move |x| (x, y))).map(|(x, y)| luminance(&img, x, y)).sum::<f64>() / 2304.0
    };
    let behind: Vec<f64> = [0.0, 0.1, 0.3, 0.6, 0.9].iter().map(|&a| layer_seen(a, 180.0)).collect();
    eprintln!("the layer lit through the slab from behind: {behind:.3?}");
    assert!(behind.windows(2).all(|w| w[1] < w[0]), "monotone: {behind:.3?}");
    assert!(behind[4] < 0.7 * behind[0], "an opaque slab takes most of the light: {behind:.3?}");
    let (clear, opaque) = (layer_seen(0.0, 0.0), layer_seen(0.9, 0.0));
    assert!((clear - opaque).abs() < 0.05 * clear, "a front light does not cross the slab: {clear:.3} vs {opaque:.3}");
}

/// Mean and 99.9th percentile of per-channel differences, in levels.
fn differ(a: &image::RgbaImage, b: &image::RgbaImage) -> (f64, f64) {
    let d = common::render::difference(a, b);
    (d.mean, d.p999)
}

/// Crossing the view plane is no jump: tilts 88° and 92° (and 89°/91°),
/// drawn by different traversals, differ no more than 4° apart elsewhere —
/// among them 4° on either side near the plane, where the light's shift
/// per slice is as large and the buffer moves on every slice (away from
/// it, between blurs it may not: `frame::plan`'s `buffer_offsets`).
#[test]
fn no_jump_where_the_light_crosses_the_view_plane() {
    let v = PhantomKind::ShadowScene.generate([48, 48, 48]);
    let tf = TransferFunction::default_for(v.modality(), v.value_range());
    let at = |tilt: f64| cpu(&v, &tf, &lit(tilt, 135.0, 0.0, (120, 90)));
    let elsewhere =
        [(20.0, 24.0), (50.0, 54.0), (80.0, 84.0), (96.0, 100.0), (126.0, 130.0)].map(|(a, b)| differ(&at(a), &at(b)));
    let (mean, p999) = elsewhere.iter().fold((0.0f64, 0.0f64), |(m, p), d| (m.max(d.0), p.max(d.1)));
    for (a, b) in [(88.0, 92.0), (89.0, 91.0)] {
        let (m, p) = differ(&at(a), &at(b));
        eprintln!("{a}° vs {b}°: mean {m:.3}, p99.9 {p}; 4° apart elsewhere at most mean {mean:.3}, p99.9 {p999}");
        assert!(m <= mean && p <= p999, "{a}° vs {b}°: mean {m:.3}, p99.9 {p} (elsewhere {mean:.3}, {p999})");
    }
    let lit_pixels = at(92.0).pixels().filter(|p| p[0] > 8).count();
    assert!(lit_pixels > 200, "the image at 92° is nearly empty ({lit_pixels} lit pixels)");
}

/// The plan: a light in front draws front to back, one behind back to
/// front, one whose cone reaches past the view plane both, the shares
/// summing to 1.
#[test]
fn the_traversal_follows_the_light() {
    use penumbra::frame::Traversal::{BackToFront, FrontToBack};
    let v = PhantomKind::ShadowScene.generate([16, 16, 16]);
    for (tilt, wanted) in
        [(20.0, vec![FrontToBack]), (90.0, vec![FrontToBack, BackToFront]), (160.0, vec![BackToFront])]
    {
        let plan = FramePlan::for_volume(&v, &lit(tilt, 135.0, 0.0, (32, 32)));
        let got: Vec<_> = plan.passes.iter().map(|p| p.traversal).collect();
        assert_eq!(got, wanted, "tilt {tilt}°");
        let shares: f32 = plan.passes.iter().map(|p| p.share).sum();
        assert!((shares - 1.0).abs() < 1e-6, "tilt {tilt}°: shares {shares}");
    }
    let at_ninety = FramePlan::for_volume(&v, &lit(90.0, 135.0, 0.0, (32, 32)));
    assert!((at_ninety.passes[0].share - 0.5).abs() < 0.01, "straight across, half the light from each side");
    let plain = FramePlan::for_volume(&v, &FrameParams { mode: Mode::Phong, ..lit(150.0, 135.0, 0.0, (32, 32)) });
    assert_eq!(plain.passes.len(), 1, "modes without occlusion draw front to back");
}
