//! `--gpu-memory` (issue 21): a volume eight times the budget is drawn
//! from a copy downsampled by the mean that fits — the volume's textures
//! stay within the budget, and the image within mean |Δ| ≤ 8/255 of the
//! fully resident one.

mod common;

use common::render::{difference, renderer, write_diff};
use penumbra::frame::{FrameParams, Mode};
use penumbra::geometry::Camera;
use penumbra::phantom::PhantomKind;
use penumbra::transfer::TransferFunction;

#[test]
fn an_eighth_of_the_memory_draws_close_to_the_full_volume() {
    const TEST: &str = "an_eighth_of_the_memory_draws_close_to_the_full_volume";
    let Some(mut r) = renderer(TEST) else { return };
    let volume = PhantomKind::SheppLogan.generate([128, 128, 128]);
    let tf = TransferFunction::default_for(volume.modality(), volume.value_range());
    let params = FrameParams {
        width: 256,
        height: 256,
        mode: Mode::Mdos,
        camera: Camera { azimuth_rad: 30f64.to_radians(), elevation_rad: 20f64.to_radians(), ..Camera::default() },
        ..FrameParams::default()
    };
    r.set_volume_budget(None);
    r.set_volume(&volume).expect("upload");
    r.set_transfer_function(&tf, volume.value_range());
    let full = r.render(&params).expect("render").image;
    let resident = r.volume_bytes();

    let budget = resident / 8;
    r.set_volume_budget(Some(budget));
    let warnings = r.set_volume(&volume).expect("upload");
    r.set_transfer_function(&tf, volume.value_range());
    let within = r.render(&params).expect("render").image;
    let used = r.volume_bytes();
    r.set_volume_budget(None);
    assert!(used <= budget && used > budget / 2, "the volume takes {used} bytes for a budget of {budget}");
    assert!(warnings.iter().any(|w| w.contains("--gpu-memory budget")), "{warnings:?}");

    let d = difference(&within, &full);
    if d.mean > 8.0 {
        let path = write_diff(TEST, &within, &full);
        panic!("mean |Δ| {:.2} levels over 8 (p99.9 {}); see {}", d.mean, d.p999, path.display());
    }
    assert!(d.mean > 0.0, "a downsampled copy cannot draw the very same image");
    eprintln!("{TEST}: {used} of {resident} bytes, mean |Δ| {:.2}, p99.9 {}", d.mean, d.p999);
}
