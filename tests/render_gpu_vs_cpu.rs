//! The GPU passes (on lavapipe) and the CPU reference implement the same
//! discrete algorithm: their images agree for every mode within
//! mean |Δ| ≤ 1/255 and 99.9th percentile ≤ 4/255 per channel. On failure
//! both images and an amplified difference are written to target/test-output/.

mod common;

use common::render::{bone_white, cpu, difference, gpu, top_view, write_diff};
use penumbra::frame::{FrameParams, Mode};
use penumbra::geometry::{Camera, LightFrame, Projection};
use penumbra::phantom::PhantomKind;
use penumbra::shading::Falloff;
use penumbra::transfer::TransferFunction;
use penumbra::volume::{Volume, VoxelData};

/// The tolerance the issue sets, in 8-bit levels.
const MEAN_LEVELS: f64 = 1.0;
const P999_LEVELS: f64 = 4.0;

fn agree(name: &str, volume: &Volume, tf: &TransferFunction, params: &FrameParams) {
    let Some(g) = gpu(volume, tf, params, name) else { return };
    let c = cpu(volume, tf, params);
    let d = difference(&g, &c);
    let opaque = c.pixels().filter(|p| p[3] > 0 && (p[0] > 8 || p[1] > 8 || p[2] > 8)).count();
    assert!(
        opaque > 100,
        "{name}: the reference image is nearly empty ({opaque} lit pixels) — the test would prove nothing"
    );
    if d.mean > MEAN_LEVELS || d.p999 > P999_LEVELS {
        let path = write_diff(name, &g, &c);
        panic!("{name}: GPU vs CPU mean {:.3}, p99.9 {}, max {} levels; see {}", d.mean, d.p999, d.max, path.display());
    }
    eprintln!("{name}: mean {:.4}, p99.9 {}, max {}", d.mean, d.p999, d.max);
}

#[test]
fn every_mode_on_the_shadow_scene() {
    let v = PhantomKind::ShadowScene.generate([64, 64, 64]);
    let tf = TransferFunction::default_for(v.modality(), v.value_range());
    for mode in Mode::ALL {
        agree(&format!("shadow-{mode}"), &v, &tf, &top_view(mode, (192, 108)));
    }
}

#[test]
fn opaque_bone_with_tilted_light_and_gaussian_falloff() {
    let v = PhantomKind::ShadowScene.generate([48, 48, 48]);
    let mut params = top_view(Mode::Mdos, (160, 120));
    params.falloff = Falloff::Gaussian;
    params.light.tilt_rad = 45f64.to_radians();
    params.light.aperture_rad = 20f64.to_radians();
    agree("bone-gaussian", &v, &bone_white(), &params);
}

/// A light behind the volume (slices back to front), and one whose cone
/// reaches past the view plane (a pass from each side, summed), in
/// orthographic and perspective views, with gradient specular (rim
/// highlights) and a clip plane.
#[test]
fn back_lights_and_lights_across_the_view_plane() {
    let v = PhantomKind::ShadowScene.generate([40, 40, 40]);
    let tf = TransferFunction::default_for(v.modality(), v.value_range());
    let centre = v.world_from_index().transform_point3(glam::DVec3::new(20.0, 20.0, 20.0));
    for (tilt, rotation, perspective) in [(150.0, 135.0, false), (80.0, 225.0, false), (120.0, 60.0, true)] {
        let mut params = FrameParams { width: 96, height: 72, gradient_specular: true, ..Default::default() };
        params.light.tilt_rad = f64::to_radians(tilt);
        params.light.rotation_rad = f64::to_radians(rotation);
        if perspective {
            params.camera.projection = Projection::Perspective { fov_y_rad: 40f64.to_radians() };
            params.clipping.push(penumbra::geometry::ClipPlane::new(centre, glam::DVec3::new(0.2, -1.0, 0.3)));
        }
        let plan = penumbra::frame::FramePlan::for_volume(&v, &params);
        let back = plan.passes.iter().any(|p| p.traversal == penumbra::frame::Traversal::BackToFront);
        assert!(back, "tilt {tilt}°: drawn back to front too");
        assert!(tilt != 80.0 || plan.passes.len() == 2, "tilt 80°: a pass from each side");
        agree(&format!("back-light-{tilt}"), &v, &tf, &params);
    }
}

/// Zoomed and panned so that the volume runs past the view's edges: the
/// occlusion modes draw over a canvas with margins, the image is its middle.
#[test]
fn views_into_a_larger_canvas() {
    let v = PhantomKind::ShadowScene.generate([48, 48, 48]);
    for mode in [Mode::Mdos, Mode::Dos] {
        let mut params = top_view(mode, (96, 64));
        params.camera.zoom = 3.0;
        params.camera.pan = glam::DVec2::new(0.4, -0.3);
        params.light.tilt_rad = 40f64.to_radians();
        let plan = penumbra::frame::FramePlan::for_volume(&v, &params);
        assert!(plan.shown.x0 > 0 && plan.shown.y0 > 0, "{mode}: no margin ({:?})", plan.shown);
        agree(&format!("canvas-{mode}"), &v, &bone_white(), &params);
    }
}

#[test]
fn perspective_views() {
    let v = PhantomKind::ShadowScene.generate([48, 48, 48]);
    let tf = TransferFunction::default_for(v.modality(), v.value_range());
    for mode in [Mode::Mdos, Mode::Raycast] {
        let mut params = top_view(mode, (160, 100));
        params.camera.projection = Projection::Perspective { fov_y_rad: 40f64.to_radians() };
        params.camera.azimuth_rad = 0.5;
        agree(&format!("perspective-{mode}"), &v, &tf, &params);
    }
}

#[test]
fn eight_bit_ultrasound_with_a_patient_fixed_light() {
    let v = PhantomKind::Ultrasound.generate([48, 48, 48]);
    let tf = TransferFunction::default_for(v.modality(), v.value_range());
    let mut params = FrameParams { width: 128, height: 96, ..Default::default() };
    params.light.frame = LightFrame::Patient { direction_in_world: glam::DVec3::new(-0.4, -0.8, 0.5) };
    params.camera = Camera { azimuth_rad: 0.3, elevation_rad: 0.2, zoom: 1.3, ..Default::default() };
    for mode in [Mode::Mdos, Mode::Mip] {
        params.mode = mode;
        agree(&format!("ultrasound-{mode}"), &v, &tf, &params);
    }
}

#[test]
fn signed_head_and_float_volumes() {
    let head = PhantomKind::SheppLogan.generate([48, 48, 48]);
    let tf = TransferFunction::default_for(head.modality(), head.value_range());
    let params = FrameParams {
        width: 128,
        height: 96,
        camera: Camera { azimuth_rad: 0.6, elevation_rad: 0.3, zoom: 1.4, ..Default::default() },
        ..Default::default()
    };
    agree("head-phong", &head, &tf, &FrameParams { mode: Mode::Phong, ..params });
    let VoxelData::I16(values) = head.voxels() else { panic!("Shepp–Logan is i16") };
    let float =
        Volume::new(head.dims(), VoxelData::F32(values.iter().map(|&v| v as f32).collect()), head.world_from_index())
            .unwrap()
            .with_modality(head.modality());
    agree("head-f32-mdos", &float, &tf, &FrameParams { mode: Mode::Mdos, background: [0.0; 4], ..params });
}

#[test]
fn exact_loads_where_the_adapter_cannot_filter() {
    // Without 16-bit normalised or filterable float textures the volume is
    // read with exact loads and interpolated in the shader.
    use penumbra::render::Renderer;
    let Some(mut ctx) = common::render::gpu_context("exact_loads_where_the_adapter_cannot_filter") else { return };
    ctx.features.remove(wgpu::Features::TEXTURE_FORMAT_16BIT_NORM | wgpu::Features::FLOAT32_FILTERABLE);
    let mut renderer = Renderer::new(ctx);
    for kind in [PhantomKind::ShadowScene, PhantomKind::Ultrasound] {
        let v = kind.generate([40, 40, 40]);
        let tf = TransferFunction::default_for(v.modality(), v.value_range());
        renderer.set_volume(&v).unwrap();
        renderer.set_transfer_function(&tf, v.value_range());
        let params = top_view(Mode::Mdos, (128, 96));
        let g = renderer.render(&params).unwrap().image;
        let c = cpu(&v, &tf, &params);
        let d = difference(&g, &c);
        assert!(d.mean <= MEAN_LEVELS && d.p999 <= P999_LEVELS, "{kind}: mean {:.3}, p99.9 {}", d.mean, d.p999);
    }
}

#[test]
fn clip_planes_crop_box_and_gradient_specular() {
    use penumbra::geometry::{ClipPlane, CropBox, CropSpace};
    let v = PhantomKind::ShadowScene.generate([64, 64, 64]);
    let tf = TransferFunction::default_for(v.modality(), v.value_range());
    for mode in Mode::ALL {
        let mut params = top_view(mode, (192, 108));
        params.camera.azimuth_rad = 0.4;
        params.camera.elevation_rad = 1.1;
        params.gradient_specular = true;
        params.shading.specular = 0.6;
        // An oblique plane through the sphere, a flipped one, and an index-space crop.
        params.clipping.push(ClipPlane::new(glam::DVec3::new(0.0, 0.0, 20.0), glam::DVec3::new(0.3, -0.2, -1.0)));
        let mut flipped = ClipPlane::new(glam::DVec3::new(30.0, 0.0, 0.0), glam::DVec3::X);
        flipped.flip = true;
        params.clipping.push(flipped);
        params.clipping.crop = Some(CropBox {
            space: CropSpace::Index,
            min: glam::DVec3::new(4.0, 0.0, 0.0),
            max: glam::DVec3::new(60.0, 50.0, 63.0),
        });
        agree(&format!("clipped-specular-{mode}"), &v, &tf, &params);
    }
}
