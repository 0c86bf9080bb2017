//! A GPU that goes away mid-session (a driver reset, an unplugged eGPU, a
//! device destroyed): every renderer call returns an error, none panics, and
//! the CLI finishes the job on the CPU reference renderer.

mod common;

use penumbra::frame::Mode;
use penumbra::geometry::Clipping;
use penumbra::mpr::{Orientation, ResliceRequest, SliceGeometry};
use penumbra::phantom::PhantomKind;
use penumbra::render::{RenderError, Renderer};

#[test]
fn every_call_on_a_lost_device_is_an_error_not_a_panic() {
    let Some(ctx) = common::render::gpu_context("every_call_on_a_lost_device_is_an_error_not_a_panic") else { return };
    let mut renderer = Renderer::new(ctx);
    let volume = PhantomKind::ShadowScene.generate([32, 32, 32]);
    renderer.set_volume(&volume).unwrap();
    let params = common::render::top_view(Mode::Mdos, (48, 32));
    let centre = volume.world_from_index().transform_point3(glam::DVec3::splat(15.5));
    let slice = ResliceRequest {
        geometry: SliceGeometry::fit(Orientation::Axial, centre, volume.dims(), volume.world_from_index(), (40, 40)),
        slab: None,
        clipping: Clipping::default(),
    };
    renderer.render(&params).expect("a frame before the loss");
    renderer.reslice(&slice).expect("a slice before the loss");
    renderer.lose_device();
    let lost = |what: &str, e: RenderError| {
        assert!(matches!(e, RenderError::Device(_)), "{what}: {e}");
        assert!(e.to_string().contains("lost"), "{what}: {e}");
    };
    let Err(e) = renderer.render(&params) else { panic!("a frame after the loss") };
    lost("render", e);
    lost("render_and_wait", renderer.render_and_wait(&params).expect_err("no frame"));
    lost("reslice", renderer.reslice(&slice).expect_err("no slice"));
    lost("set_volume", renderer.set_volume(&volume).expect_err("no upload"));
}

/// Runs `penumbra <command> --phantom shadow-scene … -o <dir>/<name>` with
/// the given backend and environment; returns stderr and the written file.
fn cli(command: &str, dir: &std::path::Path, name: &str, backend: &str, lose_gpu: bool) -> (String, Vec<u8>) {
    let out = dir.join(name);
    let mut cmd = common::penumbra();
    cmd.args([command, "--phantom", "shadow-scene", "--phantom-size", "32", "--size", "48x32", "--backend", backend])
        .arg("-o")
        .arg(&out);
    if lose_gpu {
        cmd.env("PENUMBRA_SIMULATE_GPU_LOSS", "1");
    }
    let (code, _, stderr) = common::run_command(&mut cmd, std::time::Duration::from_secs(120));
    assert_eq!(code, Some(0), "{command} {backend} (GPU lost: {lose_gpu}): {stderr}");
    (stderr, std::fs::read(&out).expect("the image was written"))
}

#[test]
fn the_cli_finishes_on_the_cpu_when_the_gpu_is_lost() {
    if common::render::gpu_context("the_cli_finishes_on_the_cpu_when_the_gpu_is_lost").is_none() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    for command in ["render", "slice"] {
        let (stderr, fallback) = cli(command, dir.path(), &format!("{command}-lost.png"), "gpu", true);
        assert!(stderr.contains("warning: the GPU failed (") && stderr.contains("lost"), "{command}: {stderr}");
        assert!(stderr.contains("backend: CPU renderer"), "{command}: {stderr}");
        let (_, reference) = cli(command, dir.path(), &format!("{command}-cpu.png"), "cpu", false);
        assert!(fallback == reference, "{command}: the fallback image is not the CPU renderer's");
        // Without the loss the GPU finishes the job itself.
        let (stderr, _) = cli(command, dir.path(), &format!("{command}-gpu.png"), "gpu", false);
        assert!(!stderr.contains("failed") && !stderr.contains("CPU renderer"), "{command}: {stderr}");
    }
}
