//! The viewer keeps the session when its GPU is lost: the render thread
//! switches to the CPU reference renderer and frames keep coming, with the
//! volume, the transfer function and the views as they were. Its own test
//! binary: the loss is switched on for the whole process.

mod common;

use egui_kittest::Harness;
use penumbra::app::{Viewer, ViewerOptions};
use std::time::{Duration, Instant};

#[test]
fn a_lost_gpu_switches_the_viewer_to_the_cpu_and_keeps_the_session() {
    if common::render::gpu_context("a_lost_gpu_switches_the_viewer_to_the_cpu_and_keeps_the_session").is_none() {
        return;
    }
    let config = std::env::temp_dir().join(format!("penumbra-gpu-loss-test-{}", std::process::id()));
    // SAFETY: set before any thread of this test binary reads the environment.
    #[allow(unsafe_code)] // set_var: the viewer reads these from the environment
    unsafe {
        std::env::set_var("PENUMBRA_CONFIG_DIR", &config);
        std::env::set_var("PENUMBRA_SIMULATE_GPU_LOSS", "1");
    }
    let mut h = Harness::builder().with_size(egui::vec2(1200.0, 800.0)).build_eframe(|cc| {
        Viewer::new(cc, ViewerOptions { backend: Some(penumbra::render::BackendChoice::Gpu), ..Default::default() })
    });
    let start = Instant::now();
    while !(h.state().link.frame_ms.is_some() && h.state().link.adapter.starts_with("CPU renderer")) {
        assert!(start.elapsed() < Duration::from_secs(90), "no CPU frame after the loss: {}", h.state().link.adapter);
        h.step();
        std::thread::sleep(Duration::from_millis(20));
    }
    let viewer = h.state();
    assert!(
        viewer.link.adapter.contains("the GPU failed") && viewer.link.adapter.contains("lost"),
        "{}",
        viewer.link.adapter
    );
    assert!(viewer.study.volume.is_some(), "the volume is kept");
    assert!(viewer.ui.error.is_none(), "no error window: {:?}", viewer.ui.error);
    // Later frames come from the CPU too: turn the view and wait for a new one.
    let shown = viewer.link.shown_frame;
    h.state_mut().study.params.camera.azimuth_rad += 0.3;
    let start = Instant::now();
    h.step();
    while h.state().link.shown_frame == shown {
        assert!(start.elapsed() < Duration::from_secs(90), "no second frame");
        h.step();
        std::thread::sleep(Duration::from_millis(20));
    }
}
