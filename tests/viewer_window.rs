//! The real app in a real window: `penumbra view --screenshot` under a
//! private Xvfb server (CI installs `xvfb`), and the message without a display.

mod common;

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// An Xvfb server on a free display number, killed on drop.
struct Xvfb {
    child: Child,
    display: String,
}

impl Xvfb {
    fn start() -> Xvfb {
        for n in 90..140 {
            if Path::new(&format!("/tmp/.X11-unix/X{n}")).exists() || Path::new(&format!("/tmp/.X{n}-lock")).exists() {
                continue;
            }
            let display = format!(":{n}");
            let mut child = Command::new("Xvfb")
                .args([display.as_str(), "-screen", "0", "1600x1000x24", "-nolisten", "tcp"])
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn()
                .expect("the window test needs Xvfb (Debian package xvfb; .ci/run installs it)");
            let start = Instant::now();
            while start.elapsed() < Duration::from_secs(10) {
                if Path::new(&format!("/tmp/.X11-unix/X{n}")).exists() {
                    return Xvfb { child, display };
                }
                std::thread::sleep(Duration::from_millis(50));
            }
            let _ = child.kill();
            let _ = child.wait();
            panic!("Xvfb {display} did not start");
        }
        panic!("no free X display number in :90…:139");
    }
}

impl Drop for Xvfb {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

#[test]
fn the_viewer_opens_a_window_draws_every_view_and_saves_a_screenshot() {
    // eframe draws the window with wgpu: no Vulkan driver, no window.
    if common::render::gpu_context("the_viewer_opens_a_window_draws_every_view_and_saves_a_screenshot").is_none() {
        return;
    }
    if common::tool("Xvfb", "the_viewer_opens_a_window_draws_every_view_and_saves_a_screenshot").is_none() {
        return;
    }
    let x = Xvfb::start();
    let dir = tempfile::tempdir().unwrap();
    let shot = dir.path().join("window.png");
    let mut cmd = common::penumbra();
    cmd.env("DISPLAY", &x.display)
        .env_remove("WAYLAND_DISPLAY")
        .env("PENUMBRA_CONFIG_DIR", dir.path())
        .env("XDG_CONFIG_HOME", dir.path())
        .env("XDG_DATA_HOME", dir.path())
        .args(["view", "--screenshot", shot.to_str().unwrap(), "--frames", "2"]);
    let (code, _, err) = common::run_command(&mut cmd, Duration::from_secs(240));
    assert_eq!(code, Some(0), "{err}");
    let img = image::open(&shot).expect("a PNG").to_rgba8();
    assert!(img.width() >= 1000 && img.height() >= 600, "{}×{}", img.width(), img.height());
    // The four views are drawn: the 3D view (top left of the central area)
    // shows the lit phantom, the slice views its grey sections.
    let (w, h) = (img.width(), img.height());
    let region_lit = |x0: f64, y0: f64, x1: f64, y1: f64| {
        let mut lit = 0;
        for y in (y0 * h as f64) as u32..(y1 * h as f64) as u32 {
            for x in (x0 * w as f64) as u32..(x1 * w as f64) as u32 {
                let p = img.get_pixel(x, y);
                if p[0].max(p[1]).max(p[2]) > 60 {
                    lit += 1;
                }
            }
        }
        lit
    };
    for (name, region) in
        [("3D", (0.3, 0.05, 0.62, 0.48)), ("axial", (0.65, 0.05, 1.0, 0.48)), ("coronal", (0.3, 0.52, 0.62, 0.95))]
    {
        let lit = region_lit(region.0, region.1, region.2, region.3);
        assert!(lit > 2000, "the {name} view is empty ({lit} lit pixels); see {}", shot.display());
    }
    // Never overwritten without --force.
    let (code, _, err) = common::run(
        &[std::ffi::OsStr::new("view"), std::ffi::OsStr::new("--screenshot"), shot.as_os_str()],
        Duration::from_secs(30),
    );
    assert_eq!(code, Some(1));
    assert!(err.contains("already exists"), "{err}");
}

#[test]
fn without_a_display_the_viewer_says_so_and_points_to_headless_rendering() {
    let mut cmd = common::penumbra();
    cmd.env_remove("DISPLAY").env_remove("WAYLAND_DISPLAY");
    let (code, _, err) = common::run_command(&mut cmd, Duration::from_secs(30));
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("no display") && err.contains("penumbra render"), "{err}");
}
