//! Geometry of the rendered image: anisotropic voxels look right, volumes
//! beyond the adapter's 3D-texture limit are downsampled with a warning.

mod common;

use common::render::{cpu, draw};
use glam::DVec3;
use penumbra::frame::{FrameParams, Mode};
use penumbra::geometry::Camera;
use penumbra::phantom::{Scene, Shape};
use penumbra::render::Renderer;
use penumbra::transfer::{ColourPoint, OpacityPoint, TransferFunction};
use penumbra::volume::{Modality, Volume};

fn opaque() -> TransferFunction {
    TransferFunction::new(
        vec![ColourPoint::new(0.0, [1.0; 3])],
        vec![OpacityPoint::new(400.0, 0.0), OpacityPoint::new(600.0, 1.0)],
    )
}

/// A 30 mm ball sampled with 1 × 1 × 3 mm voxels.
fn anisotropic_ball() -> Volume {
    let mut s = Scene::new(0.0);
    s.paint(Shape::sphere(DVec3::ZERO, 30.0), 1000.0);
    s.rasterize::<i16>([80, 80, 27], DVec3::new(1.0, 1.0, 3.0)).with_modality(Modality::Ct)
}

/// Width and height of the lit region, in pixels.
fn extent(img: &image::RgbaImage) -> (u32, u32) {
    let lit: Vec<(u32, u32)> = img.enumerate_pixels().filter(|(_, _, p)| p[0] > 128).map(|(x, y, _)| (x, y)).collect();
    let w = lit.iter().map(|p| p.0).max().unwrap() - lit.iter().map(|p| p.0).min().unwrap() + 1;
    let h = lit.iter().map(|p| p.1).max().unwrap() - lit.iter().map(|p| p.1).min().unwrap() + 1;
    (w, h)
}

#[test]
fn anisotropic_voxels_keep_a_ball_round() {
    let v = anisotropic_ball();
    // From the front the ball's z axis (3 mm voxels) runs up the screen.
    let params = FrameParams { width: 120, height: 120, mode: Mode::Slicing, ..Default::default() };
    for img in [draw(&v, &opaque(), &params), cpu(&v, &opaque(), &params)] {
        let (w, h) = extent(&img);
        assert!(w.abs_diff(h) <= 2, "the ball is {w}×{h} pixels");
        // Zoom 1 fits the box's bounding sphere to the view height: 60 px for its radius.
        let (_, radius) = penumbra::geometry::bounding_sphere(v.dims(), v.world_from_index());
        let expected = 60.0 * 60.0 / radius;
        assert!((w as f64 - expected).abs() <= 3.0, "diameter {w} px, expected {expected:.1}");
    }
}

#[test]
fn oversized_volumes_are_downsampled_with_a_warning() {
    let Some(mut ctx) = common::render::gpu_context("oversized_volumes_are_downsampled_with_a_warning") else { return };
    ctx.limits.max_texture_dimension_3d = 32;
    let mut renderer = Renderer::new(ctx);
    let v = anisotropic_ball();
    let warnings = renderer.set_volume(&v).unwrap();
    assert!(warnings.iter().any(|w| w.contains("exceeds the adapter's 3D texture limit of 32")), "{warnings:?}");
    renderer.set_transfer_function(&opaque(), v.value_range());
    let params = FrameParams {
        width: 120,
        height: 120,
        mode: Mode::Slicing,
        camera: Camera { azimuth_rad: 0.3, ..Default::default() },
        ..Default::default()
    };
    let (w, h) = extent(&renderer.render(&params).unwrap().image);
    assert!(w.abs_diff(h) <= 3 && (50..=63).contains(&w), "still a round ball in place: {w}×{h}");
}
