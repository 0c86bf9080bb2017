//! MDOS against the independent reference of its optical model
//! (`penumbra::oracle`): the same shadow, computed by the CPU renderer's
//! slices and kernels and by cone-light integrals through the volume,
//! must agree in place, width and darkness. And the picture must not
//! change with the slice spacing.

use penumbra::frame::{FrameParams, FramePlan, Mode};
use penumbra::geometry::{Camera, Projection};
use penumbra::phantom::PhantomKind;
use penumbra::transfer::TransferFunction;
use penumbra::validate::{self, Case, Height, Setup};

fn setup() -> Setup {
    Setup { height: Height::Low, voxels: 64, pixels: 128, ..Setup::default() }
}

#[test]
fn penumbra_offset_and_darkness_follow_the_oracle() {
    let mut widths = Vec::new();
    for aperture_deg in [5.0, 20.0] {
        let case = Case { aperture_deg, tilt_deg: 30.0, rotation_deg: 225.0 };
        let r = validate::run_case(&setup(), &case);
        eprintln!("{r:?}");
        let (ours, theirs) =
            (r.edge_width_px.expect("MDOS's shadow"), r.reference_edge_width_px.expect("the oracle's"));
        assert!(
            (ours / theirs - 1.0).abs() <= 0.25,
            "aperture {aperture_deg}°: penumbra {ours:.2} px, oracle {theirs:.2} px"
        );
        let offset = r.offset_error_px.unwrap();
        assert!(
            offset <= 0.1 * r.reference_offset_px.unwrap(),
            "aperture {aperture_deg}°: centroids {offset:.2} px apart"
        );
        assert!(
            r.mean_darkening_error_pct < 4.0,
            "aperture {aperture_deg}°: darkening off by {:.1} %",
            r.mean_darkening_error_pct
        );
        widths.push((ours, theirs));
    }
    let (ours, theirs) = (widths[1].0 / widths[0].0, widths[1].1 / widths[0].1);
    assert!((ours / theirs - 1.0).abs() <= 0.25, "20° over 5°: MDOS {ours:.2}×, oracle {theirs:.2}×");
}

/// A wide cone's penumbra too (40°, on the low scene, where both edges of
/// the shadow stay on the plate): within 25 % of the oracle's.
#[test]
fn a_wide_cones_penumbra_follows_the_oracle() {
    let r = validate::run_case(&setup(), &Case { aperture_deg: 40.0, tilt_deg: 30.0, rotation_deg: 225.0 });
    eprintln!("{r:?}");
    let (ours, theirs) = (r.edge_width_px.expect("MDOS's shadow"), r.reference_edge_width_px.expect("the oracle's"));
    assert!((ours / theirs - 1.0).abs() <= 0.25, "aperture 40°: penumbra {ours:.2} px, oracle {theirs:.2} px");
}

/// Where the shadow falls: within 15 % of the oracle's offset from the
/// sphere, for three tilts (a narrow cone, so the oracle is quick).
#[test]
fn shadow_offset_follows_the_oracle_within_15_percent() {
    let setup = Setup { height: Height::High, ..setup() };
    for tilt_deg in [15.0, 30.0, 45.0] {
        let r = validate::run_case(&setup, &Case { aperture_deg: 5.0, tilt_deg, rotation_deg: 225.0 });
        let (ours, theirs) = (r.offset_px.expect("MDOS's shadow"), r.reference_offset_px.expect("the oracle's"));
        assert!((ours / theirs - 1.0).abs() <= 0.15, "tilt {tilt_deg}°: offset {ours:.1} px, oracle {theirs:.1} px");
    }
}

/// In perspective a light ray crosses deeper slices farther from the
/// view's centre: near the edge of a wide view (60°, the scene panned to
/// the side) the shadow still falls where the oracle's does.
#[test]
fn perspective_shadows_at_the_views_edge_follow_the_oracle() {
    let camera = Camera {
        projection: Projection::Perspective { fov_y_rad: 60f64.to_radians() },
        pan: glam::DVec2::new(0.45, 0.0),
        ..validate::top_camera()
    };
    let setup = Setup { height: Height::High, camera, ..setup() };
    let case = Case { aperture_deg: 5.0, tilt_deg: 30.0, rotation_deg: 225.0 };
    let images = validate::images(&setup, &case);
    let from_centre = (images.sphere_px.0 - glam::DVec2::splat(setup.pixels as f64 / 2.0)).length();
    assert!(from_centre > 0.25 * setup.pixels as f64, "the sphere is {from_centre:.0} px from the view's centre");
    let r = validate::compare(&setup, &case, &images);
    eprintln!("{r:?}");
    let (ours, theirs) = (r.offset_px.expect("MDOS's shadow"), r.reference_offset_px.expect("the oracle's"));
    let apart = r.offset_error_px.unwrap();
    assert!(
        (ours / theirs - 1.0).abs() <= 0.15 && apart <= 0.15 * theirs,
        "offset {ours:.1} px, oracle {theirs:.1} px, centroids {apart:.1} px apart"
    );
}

/// The measurement: the shadow scene from above at 0.5 and 1 mm
/// slices (its voxels are 1 mm), the default light and look.
#[test]
fn slice_spacing_does_not_change_the_image() {
    let v = PhantomKind::ShadowScene.generate([128; 3]);
    let tf = TransferFunction::default_for(v.modality(), v.value_range());
    let draw = |mode: Mode, spacing: f64| {
        let p = FrameParams {
            width: 256,
            height: 256,
            mode,
            camera: Camera { elevation_rad: std::f64::consts::FRAC_PI_2, zoom: 1.6, ..Default::default() },
            slice_spacing_mm: Some(spacing),
            ..Default::default()
        };
        penumbra::reference::render(&v, &tf, &FramePlan::for_volume(&v, &p))
    };
    for mode in [Mode::Mdos, Mode::Dos] {
        let (fine, coarse) = (draw(mode, 0.5), draw(mode, 1.0));
        let d: Vec<f64> = fine.as_raw().iter().zip(coarse.as_raw()).map(|(a, b)| a.abs_diff(*b) as f64).collect();
        let mean = d.iter().sum::<f64>() / d.len() as f64;
        assert!(mean <= 2.0, "{mode}: 0.5 vs 1 mm slices differ by {mean:.2} levels on average");
        let shaded = fine.as_raw().iter().zip(draw(Mode::Slicing, 0.5).as_raw()).filter(|(a, b)| a != b).count();
        assert!(shaded > 1000, "{mode} shades the scene at all ({shaded} values differ from slicing)");
    }
}
