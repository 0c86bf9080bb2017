//! The benchmark: frame times of every mode on built-in configurations
//! (the paper's), measured one after the other in one run, so that ratios
//! such as mdos / slicing compare like with like. Frames wait for the GPU.

use crate::frame::{FrameParams, FramePlan, Mode};
use crate::geometry::Camera;
use crate::phantom::PhantomKind;
use crate::render::{RenderError, Renderer};
use crate::transfer::TransferFunction;
use crate::volume::Volume;
use std::time::{Duration, Instant};

/// A built-in configuration: a volume, a viewport and a view.
#[derive(Clone, Copy, Debug)]
pub struct BenchConfig {
    pub name: &'static str,
    pub description: &'static str,
    pub phantom: PhantomKind,
    pub dims: [usize; 3],
    pub width: u32,
    pub height: u32,
    pub camera: Camera,
}

impl BenchConfig {
    /// The paper's two set-ups: the gecko (512×512×88 at 768×407) and the
    /// foot (256³ at 531×311), both at 0.5-voxel slice spacing.
    pub fn builtin() -> [BenchConfig; 2] {
        [
            BenchConfig {
                name: "gecko",
                description: "gecko-like CT 512×512×88 (0.25×0.25×0.8 mm), top view, 768×407",
                phantom: PhantomKind::GeckoLike,
                dims: [512, 512, 88],
                width: 768,
                height: 407,
                camera: Camera {
                    elevation_rad: std::f64::consts::FRAC_PI_2,
                    zoom: 1.3,
                    ..Camera::default()
                },
            },
            BenchConfig {
                name: "foot",
                description: "CT head phantom 256³ (1 mm), anterior view, 531×311",
                phantom: PhantomKind::SheppLogan,
                dims: [256, 256, 256],
                width: 531,
                height: 311,
                camera: Camera {
                    zoom: 1.4,
                    ..Camera::default()
                },
            },
        ]
    }

    pub fn volume(&self) -> Volume {
        self.phantom.generate(self.dims)
    }
}

/// Timings of one measured series of frames.
#[derive(Clone, Debug, PartialEq)]
pub struct Timing {
    pub name: String,
    pub frames: usize,
    pub median_ms: f64,
    pub min_ms: f64,
    /// The first (warm-up) frame, with shader compilation and upload effects.
    pub first_ms: f64,
}

impl Timing {
    fn of(name: &str, first: Duration, frames: &[Duration]) -> Timing {
        let mut ms: Vec<f64> = frames.iter().map(|d| d.as_secs_f64() * 1000.0).collect();
        ms.sort_by(f64::total_cmp);
        Timing {
            name: name.to_string(),
            frames: ms.len(),
            median_ms: median(&ms),
            min_ms: ms.first().copied().unwrap_or(f64::NAN),
            first_ms: first.as_secs_f64() * 1000.0,
        }
    }
}

fn median(sorted: &[f64]) -> f64 {
    match sorted.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => sorted[n / 2],
        n => (sorted[n / 2 - 1] + sorted[n / 2]) / 2.0,
    }
}

/// What one configuration measured.
#[derive(Clone, Debug)]
pub struct ConfigResult {
    pub config: BenchConfig,
    pub slices: u32,
    /// Fraction of viewport pixels the volume changes (render cost scales with it).
    pub coverage: f64,
    pub timings: Vec<Timing>,
    pub gpu_bytes: u64,
}

impl ConfigResult {
    pub fn timing(&self, name: &str) -> Option<&Timing> {
        self.timings.iter().find(|t| t.name == name)
    }

    fn ratio(&self, a: &str, b: &str) -> Option<f64> {
        Some(self.timing(a)?.median_ms / self.timing(b)?.median_ms)
    }

    pub fn mdos_over_slicing(&self) -> Option<f64> {
        self.ratio("mdos", "slicing")
    }

    pub fn light_moving_over_static(&self) -> Option<f64> {
        self.ratio("mdos_light_moving", "mdos")
    }

    pub fn raycast_over_slicing(&self) -> Option<f64> {
        self.ratio("raycast", "slicing")
    }
}

/// How many frames to time, and of which series.
#[derive(Clone, Debug)]
pub struct BenchOptions {
    pub warmup: usize,
    pub frames: usize,
    /// Frames of the CPU reference (slow on big volumes); 0 skips it.
    pub cpu_frames: usize,
    /// Only these series (mode names, `mdos_light_moving`); all when empty.
    pub only: Vec<String>,
}

impl BenchOptions {
    fn wants(&self, name: &str) -> bool {
        self.only.is_empty() || self.only.iter().any(|n| n == name)
    }
}

/// Calls `frame(i)` for the warm-up and then the timed frames.
fn series(
    name: &str,
    opts: &BenchOptions,
    mut frame: impl FnMut(usize) -> Result<Duration, RenderError>,
) -> Result<Timing, RenderError> {
    let first = frame(0)?;
    for i in 1..opts.warmup {
        frame(i)?;
    }
    let mut times = Vec::with_capacity(opts.frames);
    for i in 0..opts.frames {
        times.push(frame(opts.warmup.max(1) + i)?);
    }
    Ok(Timing::of(name, first, &times))
}

/// Measures every mode on `volume` as `config` sets it up; `progress` hears
/// each series' name before it starts.
pub fn run(
    renderer: &mut Renderer,
    config: &BenchConfig,
    volume: &Volume,
    opts: &BenchOptions,
    progress: &mut dyn FnMut(&str),
) -> Result<ConfigResult, RenderError> {
    renderer.set_volume(volume)?;
    let tf = TransferFunction::slicer_ct_bone();
    renderer.set_transfer_function(&tf, volume.value_range());
    let base = FrameParams {
        width: config.width,
        height: config.height,
        camera: config.camera,
        ..FrameParams::default()
    };
    let turned = |params: FrameParams, i: usize| {
        let mut p = params;
        p.camera.azimuth_rad += (i as f64).to_radians();
        p
    };
    let background = renderer.render(&base)?.image;
    let coverage =
        background.pixels().filter(|p| p.0 != [0, 0, 0, 255]).count() as f64 / (config.width * config.height) as f64;
    let mut timings = Vec::new();
    for mode in [
        Mode::Slicing,
        Mode::Dos,
        Mode::Mdos,
        Mode::Phong,
        Mode::Raycast,
        Mode::Mip,
    ] {
        if !opts.wants(mode.name()) {
            continue;
        }
        progress(mode.name());
        let p = FrameParams { mode, ..base };
        timings.push(series(mode.name(), opts, |i| renderer.render_and_wait(&turned(p, i)))?);
    }
    let mdos = FrameParams {
        mode: Mode::Mdos,
        ..base
    };
    if opts.wants("mdos_light_moving") {
        progress("mdos_light_moving");
        timings.push(series("mdos_light_moving", opts, |i| {
            let mut p = mdos;
            p.light.rotation_rad += (i as f64).to_radians();
            renderer.render_and_wait(&p)
        })?);
    }
    if opts.cpu_frames > 0 && opts.wants("cpu_reference_mdos") {
        progress("cpu_reference_mdos");
        let cpu_opts = BenchOptions {
            warmup: 1,
            frames: opts.cpu_frames,
            cpu_frames: 0,
            only: Vec::new(),
        };
        timings.push(series("cpu_reference_mdos", &cpu_opts, |i| {
            let plan = FramePlan::for_volume(volume, &turned(mdos, i));
            let start = Instant::now();
            crate::reference::render(volume, &tf, &plan);
            Ok(start.elapsed())
        })?);
    }
    let slices = renderer.plan(&base)?.slice_count;
    Ok(ConfigResult {
        config: *config,
        slices,
        coverage,
        timings,
        gpu_bytes: renderer.gpu_bytes(),
    })
}

/// Peak resident memory of this process (`VmHWM`), in bytes.
pub fn peak_rss_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    Some(line.split_whitespace().nth(1)?.parse::<u64>().ok()? * 1024)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timings_take_the_median_and_minimum() {
        let d = |ms: u64| Duration::from_millis(ms);
        let t = Timing::of("x", d(100), &[d(30), d(10), d(20), d(40)]);
        assert_eq!((t.frames, t.median_ms, t.min_ms, t.first_ms), (4, 25.0, 10.0, 100.0));
    }

    #[test]
    fn builtin_configs_match_the_paper() {
        let [gecko, foot] = BenchConfig::builtin();
        assert_eq!((gecko.dims, gecko.width, gecko.height), ([512, 512, 88], 768, 407));
        assert_eq!((foot.dims, foot.width, foot.height), ([256, 256, 256], 531, 311));
    }
}
