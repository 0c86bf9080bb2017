//! The CPU renderer's skipping behind saturated pixels (`Sampling::Skipping`)
//! against every sample taken (`Sampling::Every`, the unoptimised path of
//! the same model): within mean |Δ| ≤ 0.5/255 and 99.9th percentile
//! ≤ 4/255 per channel, the bound the issue sets, over views where most
//! pixels saturate early and hidden material shadows what shows beside it,
//! for lights from several directions, apertures and fall-offs.

mod common;

use common::render::{difference, write_diff};
use penumbra::frame::{FrameParams, FramePlan, Mode};
use penumbra::geometry::{Camera, Projection};
use penumbra::phantom::PhantomKind;
use penumbra::reference::{Prepared, Sampling, render_with};
use penumbra::shading::Falloff;
use penumbra::transfer::TransferFunction;
use penumbra::volume::Volume;

const MEAN_LEVELS: f64 = 0.5;
const P999_LEVELS: f64 = 4.0;

/// Both ways of sampling, compared; the view must have saturated pixels
/// (else nothing was skipped and the comparison proves nothing).
fn agree(name: &str, volume: &Volume, tf: &TransferFunction, params: &FrameParams) {
    let prepared = Prepared::of(volume);
    let plan = FramePlan::for_volume(volume, params);
    let every = render_with(volume, &prepared, tf, &plan, Sampling::Every);
    let skipping = render_with(volume, &prepared, tf, &plan, Sampling::Skipping);
    let saturated = every.pixels().filter(|p| p[3] == 255).count();
    assert!(
        saturated * 10 > (every.width() * every.height()) as usize,
        "{name}: only {saturated} opaque pixels — nothing to skip behind"
    );
    let d = difference(&skipping, &every);
    if d.mean > MEAN_LEVELS || d.p999 > P999_LEVELS {
        let path = write_diff(name, &skipping, &every);
        panic!(
            "{name}: skipping vs every sample mean {:.3}, p99.9 {}, max {}; see {}",
            d.mean,
            d.p999,
            d.max,
            path.display()
        );
    }
    eprintln!("{name}: mean {:.4}, p99.9 {}, max {}", d.mean, d.p999, d.max);
}

fn head() -> (Volume, TransferFunction) {
    (PhantomKind::SheppLogan.generate([96, 96, 96]), TransferFunction::slicer_ct_bone())
}

fn front(mode: Mode) -> FrameParams {
    FrameParams {
        width: 200,
        height: 120,
        camera: Camera { zoom: 1.4, ..Default::default() },
        mode,
        ..Default::default()
    }
}

#[test]
fn the_head_in_mdos_and_dos() {
    let (volume, tf) = head();
    for mode in [Mode::Mdos, Mode::Dos] {
        agree(&format!("head-{mode}"), &volume, &tf, &front(mode));
    }
}

/// Lights from the viewer's direction to grazing, narrow and wide cones,
/// the Gaussian fall-off; a light behind the volume takes every sample.
#[test]
fn the_head_under_other_lights() {
    let (volume, tf) = head();
    let lights = [(37.0, 0.0, 135.0), (37.0, 80.0, 135.0), (5.0, 37.0, 135.0), (70.0, 37.0, 30.0), (37.0, 60.0, 30.0)];
    for (aperture, tilt, rotation) in lights {
        let mut params = front(Mode::Mdos);
        params.light.aperture_rad = f64::to_radians(aperture);
        params.light.tilt_rad = f64::to_radians(tilt);
        params.light.rotation_rad = f64::to_radians(rotation);
        agree(&format!("head-aperture{aperture}-tilt{tilt}-rotation{rotation}"), &volume, &tf, &params);
    }
    let params = FrameParams { falloff: Falloff::Gaussian, ..front(Mode::Mdos) };
    agree("head-gaussian", &volume, &tf, &params);
}

/// The gecko-like CT seen obliquely in perspective, and the shadow scene.
#[test]
fn a_perspective_view_and_the_shadow_scene() {
    let gecko = PhantomKind::GeckoLike.generate([128, 128, 22]);
    let params = FrameParams {
        width: 160,
        height: 120,
        camera: Camera {
            azimuth_rad: 0.5,
            elevation_rad: 1.0,
            zoom: 2.5,
            projection: Projection::Perspective { fov_y_rad: 50f64.to_radians() },
            ..Default::default()
        },
        ..Default::default()
    };
    agree("gecko-perspective", &gecko, &TransferFunction::slicer_ct_bone(), &params);
    let (_, scene) = common::render::sphere_over_plate();
    let params = FrameParams {
        width: 160,
        height: 120,
        camera: Camera { azimuth_rad: 0.35, elevation_rad: 0.26, ..Default::default() },
        ..Default::default()
    };
    agree("shadow-scene", &scene, &common::render::bone_white(), &params);
}

/// Looking down on the shadow scene: the sphere's hidden lower half casts
/// the contact shadow around it on the plate (where a coarser stride in
/// depth first showed), in the default look and in opaque bone under a
/// narrower, tilted Gaussian light.
#[test]
fn contact_shadows_from_hidden_material() {
    let v = PhantomKind::ShadowScene.generate([64, 64, 64]);
    let tf = TransferFunction::default_for(v.modality(), v.value_range());
    agree("contact-shadow", &v, &tf, &common::render::top_view(Mode::Mdos, (192, 108)));
    let v = PhantomKind::ShadowScene.generate([48, 48, 48]);
    let mut params = common::render::top_view(Mode::Mdos, (160, 120));
    params.falloff = Falloff::Gaussian;
    params.light.tilt_rad = 45f64.to_radians();
    params.light.aperture_rad = 20f64.to_radians();
    agree("contact-shadow-bone", &v, &common::render::bone_white(), &params);
}
