//! MPR reslicing in patient space: disc radii of a sphere's sections, the
//! radiological layout under rotated and flipped volume directions, value
//! readout and distances, slabs, clipping, and GPU/CPU agreement.

mod common;

use common::render::{difference, renderer, write_diff};
use glam::{DAffine3, DMat3, DVec3};
use penumbra::geometry::{ClipPlane, Clipping};
use penumbra::mpr::{
    Coverage, Orientation, ResliceRequest, Slab, SlabMode, SliceColouring, SliceGeometry, SliceValues, colourize,
    reslice, value_at,
};
use penumbra::transfer::WindowLevel;
use penumbra::volume::{Volume, VoxelData};

/// A volume whose voxel at index i holds `f(world_from_index · i)`.
fn volume_of(dims: [usize; 3], world_from_index: DAffine3, f: impl Fn(DVec3) -> f64) -> Volume {
    let mut values = Vec::with_capacity(dims.iter().product());
    for k in 0..dims[2] {
        for j in 0..dims[1] {
            for i in 0..dims[0] {
                let p = world_from_index.transform_point3(DVec3::new(i as f64, j as f64, k as f64));
                values.push(f(p).round() as i16);
            }
        }
    }
    Volume::new(dims, VoxelData::I16(values), world_from_index).expect("valid volume")
}

/// A ball of 1000 with a 2 mm linear edge: the 500 contour lies at `radius`
/// and trilinear interpolation of a linear ramp puts it there exactly.
fn ball(centre: DVec3, radius: f64) -> impl Fn(DVec3) -> f64 {
    move |p| 1000.0 * (0.5 - ((p - centre).length() - radius) / 2.0).clamp(0.0, 1.0)
}

const R: f64 = 20.0;

fn anisotropic_ball() -> (Volume, DVec3) {
    // 0.9 × 1.1 × 1.6 mm voxels, an oblique direction, off-centre ball.
    let centre = DVec3::new(3.0, -2.0, 5.0);
    let rotation = DMat3::from_euler(glam::EulerRot::ZYX, 0.5, 0.2, -0.3);
    let spacing = DVec3::new(0.9, 1.1, 1.6);
    let dims = [64, 56, 40];
    let half = DVec3::new(63.0, 55.0, 39.0) * spacing / 2.0;
    let w = DAffine3::from_mat3_translation(rotation * DMat3::from_diagonal(spacing), centre - rotation * half);
    (volume_of(dims, w, ball(centre, R)), centre)
}

fn request(v: &Volume, orientation: Orientation, through: DVec3, size: (u32, u32)) -> ResliceRequest {
    ResliceRequest {
        geometry: SliceGeometry::fit(orientation, through, v.dims(), v.world_from_index(), size),
        slab: None,
        clipping: Clipping::default(),
    }
}

/// The GPU's reslice; `None` without an adapter (SKIPPED printed for `test`).
fn gpu_reslice(v: &Volume, r: &ResliceRequest, test: &str) -> Option<SliceValues> {
    let mut renderer = renderer(test)?;
    renderer.set_volume(v).expect("upload");
    Some(renderer.reslice(r).expect("reslice"))
}

/// The CPU's reslice and, where there is an adapter, the GPU's.
fn reslices(v: &Volume, r: &ResliceRequest, test: &str) -> Vec<(&'static str, SliceValues)> {
    let mut out = vec![("cpu", reslice(v, r))];
    out.extend(gpu_reslice(v, r, test).map(|s| ("gpu", s)));
    out
}

/// Radius in pixels of the region above `threshold`, from its area.
fn disc_radius_px(s: &SliceValues, threshold: f32) -> f64 {
    let n = s.values.iter().filter(|v| **v > threshold).count();
    (n as f64 / std::f64::consts::PI).sqrt()
}

#[test]
fn a_sphere_sliced_at_height_h_shows_a_disc_of_radius_sqrt_r2_minus_h2() {
    let (v, centre) = anisotropic_ball();
    let oblique = Orientation::Oblique { normal: DVec3::new(1.0, -2.0, 0.5) };
    for orientation in [Orientation::Axial, Orientation::Coronal, Orientation::Sagittal, oblique] {
        for h in [0.0, 9.0, 16.0] {
            let through = centre + orientation.normal() * h;
            let r = request(&v, orientation, through, (160, 160));
            for (backend, s) in reslices(&v, &r, "a_sphere_sliced_at_height_h_shows_a_disc_of_radius_sqrt_r2_minus_h2")
            {
                let expected = (R * R - h * h).sqrt() / r.geometry.pixel_mm;
                let measured = disc_radius_px(&s, 500.0);
                assert!(
                    (measured - expected).abs() < 1.0,
                    "{orientation} h {h} ({backend}): disc radius {measured:.2} px, expected {expected:.2} px"
                );
                // The disc is round on screen although the voxels are not cubes.
                let (cx, cy) = r.geometry.pixel_of(centre);
                let (mut xs, mut ys) = (Vec::new(), Vec::new());
                for y in 0..s.geometry.height {
                    for x in 0..s.geometry.width {
                        if s.value_at_pixel(x, y).is_some_and(|v| v > 500.0) {
                            xs.push(x as f64 + 0.5 - cx);
                            ys.push(y as f64 + 0.5 - cy);
                        }
                    }
                }
                let extent = |d: &[f64]| d.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                assert!((extent(&xs) - extent(&ys)).abs() < 1.5, "{orientation} h {h}: not round");
            }
        }
    }
}

/// A marker blob of 1000, radius 4 mm, 20 mm from `c` towards `towards`.
fn marker(c: DVec3, towards: DVec3) -> impl Fn(DVec3) -> f64 {
    move |p| if (p - (c + towards * 20.0)).length() < 4.0 { 1000.0 } else { 0.0 }
}

/// The centroid of the pixels above half the marker's value.
fn marker_pixel(s: &SliceValues) -> Option<(f64, f64)> {
    let (mut sx, mut sy, mut n) = (0.0, 0.0, 0.0);
    for y in 0..s.geometry.height {
        for x in 0..s.geometry.width {
            if s.value_at_pixel(x, y).is_some_and(|v| v > 500.0) {
                sx += x as f64 + 0.5;
                sy += y as f64 + 0.5;
                n += 1.0;
            }
        }
    }
    (n > 0.0).then(|| (sx / n, sy / n))
}

#[test]
fn the_layout_follows_patient_space_whatever_the_volume_directions() {
    let c = DVec3::new(-10.0, 30.0, 100.0);
    let directions = [
        ("LPS identity", DMat3::IDENTITY),
        ("x flipped", DMat3::from_diagonal(DVec3::new(-1.0, 1.0, 1.0))),
        ("RAS-flipped", DMat3::from_diagonal(DVec3::new(-1.0, -1.0, 1.0))),
        ("oblique", DMat3::from_euler(glam::EulerRot::ZXY, 0.52, 0.35, 0.0)),
        ("slices inferior first, rows swapped", DMat3::from_cols(DVec3::Y, DVec3::X, -DVec3::Z)),
    ];
    for (name, direction) in directions {
        let dims = [48, 48, 40];
        let spacing = DVec3::new(1.2, 1.2, 1.5);
        let half = DVec3::new(47.0, 47.0, 39.0) * spacing / 2.0;
        let w = DAffine3::from_mat3_translation(direction * DMat3::from_diagonal(spacing), c - direction * half);
        // (orientation, marker direction, where it must appear from the centre: +x right, +y down)
        let (left, anterior, superior) = (DVec3::X, -DVec3::Y, DVec3::Z);
        let cases = [
            (Orientation::Axial, left, (1.0, 0.0)),      // the patient's left on screen right
            (Orientation::Axial, anterior, (0.0, -1.0)), // anterior up
            (Orientation::Coronal, left, (1.0, 0.0)),
            (Orientation::Coronal, superior, (0.0, -1.0)),
            (Orientation::Sagittal, anterior, (-1.0, 0.0)), // anterior on screen left
            (Orientation::Sagittal, superior, (0.0, -1.0)),
        ];
        for (orientation, towards, (ex, ey)) in cases {
            let v = volume_of(dims, w, marker(c, towards));
            let r = request(&v, orientation, c, (128, 128));
            let s = reslice(&v, &r);
            let (cx, cy) = r.geometry.pixel_of(c);
            let (mx, my) =
                marker_pixel(&s).unwrap_or_else(|| panic!("{name} {orientation}: marker {towards} not in the slice"));
            let want = (cx + ex * 20.0 / r.geometry.pixel_mm, cy + ey * 20.0 / r.geometry.pixel_mm);
            assert!(
                (mx - want.0).hypot(my - want.1) < 1.5,
                "{name} {orientation}: marker {towards} at ({mx:.1}, {my:.1}), expected ({:.1}, {:.1})",
                want.0,
                want.1
            );
        }
    }
}

#[test]
fn the_readout_is_the_voxel_value_at_voxel_centres_and_distances_are_exact() {
    let (v, centre) = anisotropic_ball();
    let w = v.world_from_index();
    for ijk in [[0, 0, 0], [31, 27, 19], [63, 55, 39], [10, 40, 5], [40, 12, 33]] {
        let p = w.transform_point3(DVec3::new(ijk[0] as f64, ijk[1] as f64, ijk[2] as f64));
        assert_eq!(value_at(&v, p), Some(v.value(ijk[0], ijk[1], ijk[2])), "voxel {ijk:?}");
    }
    assert_eq!(value_at(&v, centre + DVec3::splat(500.0)), None, "outside the volume");

    // Two marker centres 20·√2 mm apart, found on an axial slice and
    // measured back in patient mm: within half a voxel.
    let c = DVec3::new(5.0, -8.0, 12.0);
    let spacing = DVec3::new(0.8, 0.8, 2.0);
    let half = DVec3::new(63.0, 63.0, 31.0) * spacing / 2.0;
    let w = DAffine3::from_mat3_translation(DMat3::from_diagonal(spacing), c - half);
    let at = |towards| {
        let v = volume_of([64, 64, 32], w, marker(c, towards));
        let r = request(&v, Orientation::Axial, c, (200, 200));
        let (x, y) = marker_pixel(&reslice(&v, &r)).expect("marker on the slice");
        r.geometry.patient_at(x, y)
    };
    let measured = (at(DVec3::X) - at(-DVec3::Y)).length();
    let truth = (DVec3::X * 20.0 - (-DVec3::Y * 20.0)).length();
    assert!((measured - truth).abs() < 0.4, "distance {measured:.3} mm, expected {truth:.3} mm");
}

#[test]
fn slabs_combine_across_their_thickness() {
    // A small bright ball 5 mm above the plane and a dark one 5 mm below,
    // in a field that ramps linearly along z.
    let c = DVec3::ZERO;
    let field = move |p: DVec3| {
        let mut v = 100.0 + 10.0 * p.z;
        if (p - DVec3::new(10.0, 0.0, 5.0)).length() < 2.5 {
            v = 3000.0;
        }
        if (p - DVec3::new(-10.0, 0.0, -5.0)).length() < 2.5 {
            v = -3000.0;
        }
        v
    };
    let w = DAffine3::from_mat3_translation(DMat3::IDENTITY, DVec3::splat(-31.5));
    let v = volume_of([64, 64, 64], w, field);
    let thin = request(&v, Orientation::Axial, c, (128, 128));
    let slab = |mode| ResliceRequest { slab: Some(Slab { thickness_mm: 14.0, mode }), ..thin };
    let max = |s: &SliceValues| s.values.iter().copied().fold(f32::MIN, f32::max);
    let min = |s: &SliceValues| s.values.iter().copied().fold(f32::MAX, f32::min);
    let thin_values = reslice(&v, &thin);
    assert!(max(&thin_values) < 500.0 && min(&thin_values) > -500.0, "neither ball cuts the thin slice");
    let test = "slabs_combine_across_their_thickness";
    for (backend, s) in reslices(&v, &slab(SlabMode::Mip), test) {
        assert!(max(&s) > 2900.0, "{backend}: the MIP slab shows the bright ball");
    }
    for (backend, s) in reslices(&v, &slab(SlabMode::MinIp), test) {
        assert!(min(&s) < -2900.0, "{backend}: the MinIP slab shows the dark ball");
    }
    // The mean of a linear ramp over a centred slab is its centre value.
    for (backend, mean) in reslices(&v, &slab(SlabMode::Mean), test) {
        let (x, y) = thin.geometry.pixel_of(DVec3::new(0.0, 20.0, 0.0));
        let got = mean.value_at_pixel(x as u32, y as u32).expect("inside");
        assert!((got - 100.0).abs() < 0.5, "{backend}: slab mean {got}");
    }
}

#[test]
fn clipped_away_parts_are_marked_and_shown_dimmed() {
    let (v, centre) = anisotropic_ball();
    let mut r = request(&v, Orientation::Axial, centre, (128, 128));
    // Keep the patient's left half.
    r.clipping.push(ClipPlane::new(centre, DVec3::X));
    let colouring = SliceColouring::Window(WindowLevel { width: 1000.0, centre: 500.0 });
    for (backend, s) in reslices(&v, &r, "clipped_away_parts_are_marked_and_shown_dimmed") {
        let img = colourize(&s, &colouring);
        let (cx, cy) = r.geometry.pixel_of(centre);
        let right_of_screen = (cx + 10.0 / r.geometry.pixel_mm) as u32;
        let left_of_screen = (cx - 10.0 / r.geometry.pixel_mm) as u32;
        let y = cy as u32;
        assert_eq!(s.coverage[(y * 128 + right_of_screen) as usize], Coverage::Kept, "{backend}");
        assert_eq!(s.coverage[(y * 128 + left_of_screen) as usize], Coverage::Clipped, "{backend}");
        let kept = img.get_pixel(right_of_screen, y)[0];
        let dimmed = img.get_pixel(left_of_screen, y)[0];
        assert_eq!(kept, 255, "{backend}: the ball's inside, kept");
        assert_eq!(dimmed, (255.0 * penumbra::mpr::CLIPPED_DIMMING).round() as u8, "{backend}: dimmed");
    }
}

#[test]
fn gpu_and_cpu_reslices_agree() {
    let v = penumbra::phantom::PhantomKind::SheppLogan.generate([64, 64, 48]);
    let window = SliceColouring::Window(WindowLevel { width: 200.0, centre: 40.0 });
    let c = v.world_from_index().transform_point3(DVec3::new(31.5, 31.5, 23.5)) + DVec3::new(0.0, 0.0, 3.3);
    let oblique = Orientation::Oblique { normal: DVec3::new(0.3, -0.4, 1.0) };
    for (name, orientation, slab) in [
        ("axial", Orientation::Axial, None),
        ("coronal", Orientation::Coronal, None),
        ("sagittal-mip", Orientation::Sagittal, Some(Slab { thickness_mm: 10.0, mode: SlabMode::Mip })),
        ("oblique-mean", oblique, Some(Slab { thickness_mm: 6.0, mode: SlabMode::Mean })),
        ("oblique-minip", oblique, Some(Slab { thickness_mm: 6.0, mode: SlabMode::MinIp })),
    ] {
        let r = ResliceRequest { slab, ..request(&v, orientation, c, (192, 160)) };
        let Some(gpu) = gpu_reslice(&v, &r, "gpu_and_cpu_reslices_agree") else { return };
        let cpu = reslice(&v, &r);
        let mismatched = cpu.coverage.iter().zip(&gpu.coverage).filter(|(a, b)| a != b).count();
        assert!(mismatched <= 2 * 192, "{name}: coverage differs on {mismatched} px");
        let (a, b) = (colourize(&cpu, &window), colourize(&gpu, &window));
        let d = difference(&a, &b);
        if d.mean > 1.0 || d.p999 > 4.0 {
            let path = write_diff(&format!("mpr-{name}"), &b, &a);
            panic!("{name}: GPU vs CPU mean {:.3}, p99.9 {} levels; see {}", d.mean, d.p999, path.display());
        }
        eprintln!("{name}: mean {:.4}, p99.9 {}, max {}", d.mean, d.p999, d.max);
    }
}

#[test]
fn real_ct_and_mr_are_laid_out_radiologically() {
    let Some(data) = common::shared_data("mpr real CT and MR layout") else {
        return;
    };
    for path in ["ct_pancreas_philips/uncompressed", "mr_brain_nrrd/brain1_image.nrrd"] {
        let v = penumbra::io::load(&data.join(path), &Default::default()).expect("loads");
        let d = v.dims();
        let w = v.world_from_index();
        let mid = DVec3::new(d[0] as f64 - 1.0, d[1] as f64 - 1.0, d[2] as f64 - 1.0) / 2.0;
        let centre = w.transform_point3(mid);
        let world = |i: f64, j: f64, k: f64| w.transform_point3(DVec3::new(i, j, k));
        for orientation in Orientation::STANDARD {
            let r = request(&v, orientation, centre, (256, 256));
            let g = r.geometry;
            let l = g.letters();
            let expected = match orientation {
                Orientation::Axial => ["R", "L", "A", "P"],
                Orientation::Coronal => ["R", "L", "S", "I"],
                _ => ["A", "P", "S", "I"],
            };
            assert_eq!([l.left.as_str(), l.right.as_str(), l.top.as_str(), l.bottom.as_str()], expected, "{path}");
            // Screen sides from the file's own geometry: the column whose
            // patient x is larger (further left) lies further right on axial
            // and coronal views; more anterior (smaller y) higher on axial.
            let (a, b) = (world(0.0, mid.y, mid.z), world(d[0] as f64 - 1.0, mid.y, mid.z));
            let (ax, bx) = (g.pixel_of(a).0, g.pixel_of(b).0);
            if orientation != Orientation::Sagittal {
                assert_eq!(ax < bx, a.x < b.x, "{path} {orientation}: columns on the wrong sides");
            }
            let (a, b) = (world(mid.x, 0.0, mid.z), world(mid.x, d[1] as f64 - 1.0, mid.z));
            match orientation {
                Orientation::Axial => assert_eq!(g.pixel_of(a).1 < g.pixel_of(b).1, a.y < b.y, "{path}"),
                Orientation::Sagittal => assert_eq!(g.pixel_of(a).0 < g.pixel_of(b).0, a.y < b.y, "{path}"),
                _ => {}
            }
            // The slice's values are the volume's at the pixels' patient points.
            let s = reslice(&v, &r);
            for (x, y) in [(128u32, 128u32), (100, 150), (180, 90)] {
                let p = g.patient_at(x as f64 + 0.5, y as f64 + 0.5);
                match (s.value_at_pixel(x, y), value_at(&v, p)) {
                    (Some(a), Some(b)) => {
                        assert!((a as f64 - b).abs() < 0.5, "{path} {orientation} ({x}, {y}): {a} vs {b}");
                    }
                    (a, b) => assert_eq!(a.is_some(), b.is_some(), "{path} {orientation} ({x}, {y})"),
                }
            }
        }
    }
}
