//! Rendering helpers for the GPU and phantom tests: one shared lavapipe
//! renderer, image comparison with the tolerance table, shadow measurements.
#![allow(dead_code)]

use glam::{DVec2, DVec3};
use penumbra::frame::{FrameParams, FramePlan, Mode};
use penumbra::geometry::Camera;
use penumbra::render::{AdapterPreference, GpuContext, Renderer};
use penumbra::transfer::{ColourPoint, OpacityPoint, TransferFunction};
use penumbra::volume::Volume;
use std::path::PathBuf;
use std::sync::{Mutex, OnceLock};

/// A headless GPU context on the software adapter first (re_renderer's test
/// context does the same: deterministic images), or `None` where the
/// machine has no Vulkan driver: then `SKIPPED` is printed for `test`, or,
/// with PENUMBRA_REQUIRE_GPU set (CI sets it), the test fails with the reason.
pub fn gpu_context(test: &str) -> Option<GpuContext> {
    match GpuContext::headless(AdapterPreference::Software) {
        Ok(ctx) => Some(ctx),
        Err(e) => {
            skip(test, &e.to_string());
            None
        }
    }
}

fn skip(test: &str, reason: &str) {
    assert!(
        std::env::var_os("PENUMBRA_REQUIRE_GPU").is_none(),
        "{test}: PENUMBRA_REQUIRE_GPU is set and no GPU adapter opens ({reason}); install mesa-vulkan-drivers (see .ci/run)"
    );
    use std::io::Write;
    let _ =
        writeln!(std::io::stderr(), "SKIPPED {test} on the GPU: {reason}; install mesa-vulkan-drivers for lavapipe");
}

/// The test binary's one renderer, or why there is none.
fn shared() -> &'static Result<Mutex<Renderer>, String> {
    static RENDERER: OnceLock<Result<Mutex<Renderer>, String>> = OnceLock::new();
    RENDERER.get_or_init(|| match GpuContext::headless(AdapterPreference::Software) {
        Ok(ctx) => {
            eprintln!("GPU tests on: {}", ctx.describe());
            Ok(Mutex::new(Renderer::new(ctx)))
        }
        Err(e) => Err(e.to_string()),
    })
}

/// The shared test renderer, or `None` without an adapter (SKIPPED printed
/// for `test`; a failure under PENUMBRA_REQUIRE_GPU).
pub fn renderer(test: &str) -> Option<std::sync::MutexGuard<'static, Renderer>> {
    match shared() {
        Ok(r) => Some(r.lock().unwrap_or_else(|e| e.into_inner())),
        Err(reason) => {
            skip(test, reason);
            None
        }
    }
}

/// The GPU's image, for tests that compare it with something (the CPU
/// renderer, a golden image); `None` without an adapter.
pub fn gpu(volume: &Volume, tf: &TransferFunction, params: &FrameParams, test: &str) -> Option<image::RgbaImage> {
    let mut r = renderer(test)?;
    r.set_volume(volume).expect("upload");
    r.set_transfer_function(tf, volume.value_range());
    Some(r.render(params).expect("render").image)
}

/// An image for tests of what a frame shows (shadows, clipping, presets):
/// drawn on the GPU, or by the CPU renderer where there is no adapter —
/// the two agree within the tolerances of tests/render_gpu_vs_cpu.rs, so
/// these tests hold on a machine without a Vulkan driver too.
pub fn draw(volume: &Volume, tf: &TransferFunction, params: &FrameParams) -> image::RgbaImage {
    match shared() {
        Ok(_) => gpu(volume, tf, params, "draw").expect("a renderer"),
        Err(reason) => {
            static SAID: std::sync::Once = std::sync::Once::new();
            SAID.call_once(|| {
                assert!(
                    std::env::var_os("PENUMBRA_REQUIRE_GPU").is_none(),
                    "PENUMBRA_REQUIRE_GPU is set and no GPU adapter opens ({reason})"
                );
                eprintln!("no GPU adapter ({reason}): images are drawn by the CPU renderer");
            });
            cpu(volume, tf, params)
        }
    }
}

pub fn cpu(volume: &Volume, tf: &TransferFunction, params: &FrameParams) -> image::RgbaImage {
    penumbra::reference::render(volume, tf, &FramePlan::for_volume(volume, params))
}

/// Opaque white above 500 HU, transparent below: sphere, plate and rod
/// only, so shadows on the plate are all there is to see.
pub fn bone_white() -> TransferFunction {
    bone_of(1.0)
}

/// Bone (500–900 HU ramp) in one grey level `g`.
pub fn bone_of(g: f64) -> TransferFunction {
    TransferFunction::new(
        vec![ColourPoint::new(-1000.0, [g; 3]), ColourPoint::new(2000.0, [g; 3])],
        vec![OpacityPoint::new(500.0, 0.0), OpacityPoint::new(900.0, 1.0)],
    )
}

/// The shadow scene without its rod, so the sphere's is the only shadow (64³).
pub fn sphere_over_plate() -> (penumbra::phantom::ShadowScene, Volume) {
    let s = penumbra::phantom::ShadowScene { rod_radius_mm: 0.0, ..Default::default() };
    let v = s.generate([64, 64, 64]);
    (s, v)
}

/// The same scene without the sphere: the plate as it looks unshadowed
/// (the model darkens an opaque surface's own interior too).
pub fn empty_plate() -> Volume {
    penumbra::phantom::ShadowScene { rod_radius_mm: 0.0, sphere_radius_mm: 0.0, ..Default::default() }
        .generate([64, 64, 64])
}

/// Looking down on the shadow scene's plate from superior.
pub fn top_view(mode: Mode, size: (u32, u32)) -> FrameParams {
    FrameParams {
        width: size.0,
        height: size.1,
        camera: Camera { elevation_rad: std::f64::consts::FRAC_PI_2, zoom: 1.6, ..Default::default() },
        mode,
        ..Default::default()
    }
}

/// Per-pixel absolute differences, all channels.
pub struct Difference {
    pub mean: f64,
    pub p999: f64,
    pub max: u8,
}

pub fn difference(a: &image::RgbaImage, b: &image::RgbaImage) -> Difference {
    assert_eq!(a.dimensions(), b.dimensions());
    let mut d: Vec<u8> = a.as_raw().iter().zip(b.as_raw()).map(|(x, y)| x.abs_diff(*y)).collect();
    let mean = d.iter().map(|&v| v as f64).sum::<f64>() / d.len() as f64;
    d.sort_unstable();
    let p999 = d[((d.len() as f64 * 0.999) as usize).min(d.len() - 1)] as f64;
    Difference { mean, p999, max: *d.last().unwrap_or(&0) }
}

/// Where failing comparisons write their images for a person to look at.
pub fn output_dir() -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("target/test-output");
    std::fs::create_dir_all(&dir).expect("create target/test-output");
    dir
}

/// Writes `actual`, `expected` and a ×8 amplified difference image.
pub fn write_diff(name: &str, actual: &image::RgbaImage, expected: &image::RgbaImage) -> PathBuf {
    let dir = output_dir();
    actual.save(dir.join(format!("{name}-actual.png"))).expect("save");
    expected.save(dir.join(format!("{name}-expected.png"))).expect("save");
    let diff = image::RgbaImage::from_fn(actual.width(), actual.height(), |x, y| {
        let (a, e) = (actual.get_pixel(x, y), expected.get_pixel(x, y));
        let c = |i: usize| (a[i].abs_diff(e[i]) as u32 * 8).min(255) as u8;
        image::Rgba([c(0), c(1), c(2), 255])
    });
    let path = dir.join(format!("{name}-diff.png"));
    diff.save(&path).expect("save");
    path
}

/// Mean of R, G, B in [0, 1]: the library's, which the shadow figures use.
pub use penumbra::oracle::measure::luminance;

/// Pixel position of a world point in a frame.
pub fn pixel_of(plan: &FramePlan, world: DVec3) -> DVec2 {
    plan.view.pixel_of(plan.view.view_from_world.transform_point3(world))
}

/// Darkening of `shaded` against `unshaded` on the plate: for each pixel not
/// within `exclude` (centre, radius) discs, 1 − shaded/unshaded where the
/// unshaded image shows the plate. Returns (weight, pixel) pairs.
pub fn plate_darkening(
    shaded: &image::RgbaImage,
    unshaded: &image::RgbaImage,
    exclude: &[(DVec2, f64)],
) -> Vec<(f64, DVec2)> {
    let mut out = Vec::new();
    for y in 0..shaded.height() {
        for x in 0..shaded.width() {
            let p = DVec2::new(x as f64 + 0.5, y as f64 + 0.5);
            if exclude.iter().any(|(c, r)| (p - *c).length() < *r) {
                continue;
            }
            let base = luminance(unshaded, x, y);
            if base < 0.2 {
                continue; // not the plate (a lit surface, even at grazing light)
            }
            let dark = (1.0 - luminance(shaded, x, y) / base).max(0.0);
            if dark > 0.0 {
                out.push((dark, p));
            }
        }
    }
    out
}

/// Weighted centroid and RMS radius of darkening above `threshold`.
pub fn shadow_moments(darkening: &[(f64, DVec2)], threshold: f64) -> Option<(DVec2, f64, f64)> {
    let pts: Vec<&(f64, DVec2)> = darkening.iter().filter(|(d, _)| *d > threshold).collect();
    let total: f64 = pts.iter().map(|(d, _)| d).sum();
    if total <= 0.0 {
        return None;
    }
    let centroid = pts.iter().map(|(d, p)| *p * *d).sum::<DVec2>() / total;
    let spread = (pts.iter().map(|(d, p)| (*p - centroid).length_squared() * d).sum::<f64>() / total).sqrt();
    Some((centroid, spread, total))
}
