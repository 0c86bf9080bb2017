//! The benchmark: frame times of every mode on built-in configurations
//! (the paper's), on the GPU and on the CPU renderer, measured one after
//! the other in one run, so that ratios such as mdos / slicing compare like
//! with like. GPU frames wait for the GPU.

use crate::frame::{FrameParams, FramePlan, Mode};
use crate::geometry::Camera;
use crate::phantom::PhantomKind;
use crate::reference::Prepared;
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
                camera: Camera { elevation_rad: std::f64::consts::FRAC_PI_2, zoom: 1.3, ..Camera::default() },
            },
            BenchConfig {
                name: "foot",
                description: "CT head phantom 256³ (1 mm), anterior view, 531×311",
                phantom: PhantomKind::SheppLogan,
                dims: [256, 256, 256],
                width: 531,
                height: 311,
                camera: Camera { zoom: 1.4, ..Camera::default() },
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
    /// Host time to derive a frame's plan (view, slices, kernels) after the
    /// light moved: what light interaction costs beyond the frame itself.
    pub plan_after_light_move_us: f64,
    /// Fraction of viewport pixels the volume changes (render cost scales with it).
    pub coverage: f64,
    pub timings: Vec<Timing>,
    /// `mdos` on the backend `auto` picks: the GPU series' name it copies.
    pub mdos_default: Option<&'static str>,
    /// GPU memory the volume and buffers take (0 without a GPU).
    pub gpu_bytes: u64,
    /// What the CPU renderer derives from the volume once (ms).
    pub cpu_prepare_ms: Option<f64>,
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

    pub fn interactive_over_full(&self) -> Option<f64> {
        self.ratio("mdos_interactive", "mdos")
    }

    pub fn back_light_over_front(&self) -> Option<f64> {
        self.ratio("mdos_back_light", "mdos")
    }

    /// The GPU path's `mode` with every sample taken over the same with
    /// empty-space skipping: what the skipping saves.
    pub fn every_sample_over_skipping(&self, mode: &str) -> Option<f64> {
        self.ratio(&format!("{mode}{EVERY_SAMPLE}"), mode)
    }

    /// The same ratios for the CPU renderer's series.
    pub fn cpu_ratio(&self, a: &str, b: &str) -> Option<f64> {
        self.ratio(&format!("cpu_{a}"), &format!("cpu_{b}"))
    }
}

/// How many frames to time, and of which series.
#[derive(Clone, Debug)]
pub struct BenchOptions {
    pub warmup: usize,
    pub frames: usize,
    /// Only these series (mode names, `mdos_light_moving`, each also with
    /// `cpu_` before it; `slicing_every_sample`, `mdos_every_sample` without);
    /// all when empty.
    pub only: Vec<String>,
    /// Whether `auto` would draw on the GPU here (a hardware adapter).
    pub auto_uses_gpu: bool,
}

impl BenchOptions {
    fn wants(&self, name: &str) -> bool {
        self.only.is_empty() || self.only.iter().any(|n| n == name)
    }
}

/// A series' frame parameters in round `i`.
type Frames = Box<dyn Fn(usize) -> FrameParams>;

/// The GPU series drawn with every sample taken
/// (`Renderer::set_empty_space_skipping`), named so.
const EVERY_SAMPLE: &str = "_every_sample";

/// The series (for each backend; those named `*_every_sample`, the GPU
/// path's alone): each mode with the camera turning 1° per frame, MDOS with
/// the light turning too, MDOS with the light mirrored behind the view
/// plane (tilt 180° − the default's: slices back to front), and MDOS as the
/// viewer draws it while the camera moves (half the resolution, twice the
/// slice spacing, shadows kept).
fn series(base: FrameParams, default_spacing_mm: f64) -> Vec<(&'static str, Frames)> {
    let turned = move |mode: Mode| {
        move |i: usize| {
            let mut p = FrameParams { mode, ..base };
            p.camera.azimuth_rad += (i as f64).to_radians();
            p
        }
    };
    let mut list: Vec<(&'static str, Frames)> =
        Mode::ALL.into_iter().map(|m| (m.name(), Box::new(turned(m)) as Frames)).collect();
    list.push((
        "mdos_light_moving",
        // The camera turns as in the `mdos` series, so that the two differ
        // only in the light: its kernel is rebuilt for every frame.
        Box::new(move |i| {
            let mut p = turned(Mode::Mdos)(i);
            p.light.rotation_rad += (i as f64).to_radians();
            p
        }),
    ));
    list.push((
        "mdos_back_light",
        Box::new(move |i| {
            let mut p = turned(Mode::Mdos)(i);
            p.light.tilt_rad = std::f64::consts::PI - p.light.tilt_rad;
            p
        }),
    ));
    // The GPU path's unoptimised sampling beside its own: every sample
    // taken, none skipped in bricks that cannot show (`EVERY_SAMPLE`).
    list.push(("slicing_every_sample", Box::new(turned(Mode::Slicing))));
    list.push(("mdos_every_sample", Box::new(turned(Mode::Mdos))));
    list.push((
        "mdos_interactive",
        Box::new(move |i| FrameParams {
            width: (base.width / 2).max(1),
            height: (base.height / 2).max(1),
            slice_spacing_mm: Some(2.0 * default_spacing_mm),
            ..turned(Mode::Mdos)(i)
        }),
    ));
    list
}

/// Measures every mode on `volume` as `config` sets it up, on `gpu` when
/// given and on the CPU renderer when `cpu` is set. The series of each
/// backend are timed round-robin — one frame of each, then the next round —
/// so that a slow spell on a shared machine hits all of them alike and the
/// ratios stay fair. `progress` hears about each round.
pub fn run(
    mut gpu: Option<&mut Renderer>,
    cpu: bool,
    config: &BenchConfig,
    volume: &Volume,
    opts: &BenchOptions,
    progress: &mut dyn FnMut(&str),
) -> Result<ConfigResult, RenderError> {
    let tf = TransferFunction::slicer_ct_bone();
    let base =
        FrameParams { width: config.width, height: config.height, camera: config.camera, ..FrameParams::default() };
    let plan = FramePlan::for_volume(volume, &base);
    let (default_spacing, slices) = (plan.slice_spacing_mm as f64, plan.slice_count);
    // What the CPU renderer derives from the volume, once: for its series
    // and, without a GPU, for the coverage image.
    let start = Instant::now();
    let prepared = (cpu || gpu.is_none()).then(|| Prepared::of(volume));
    let cpu_prepare_ms = prepared.as_ref().map(|_| start.elapsed().as_secs_f64() * 1000.0);
    let mut timings = Vec::new();
    let mut gpu_bytes = 0;
    let image = match (gpu.as_deref_mut(), &prepared) {
        (Some(renderer), _) => {
            // The transfer function first: a volume over the GPU budget
            // keeps the bricks it shows.
            renderer.set_transfer_function(&tf, volume.value_range());
            renderer.set_volume(volume)?;
            let series = wanted(series(base, default_spacing), opts, "");
            // Bricks (over a budget) stream in for each frame's view, as in the viewer.
            let frame = |renderer: &mut crate::render::Renderer, name: &str, p: &FrameParams| {
                renderer.set_empty_space_skipping(!name.ends_with(EVERY_SAMPLE));
                renderer.stream_bricks(volume, p)?;
                renderer.render_and_wait(p)
            };
            timings.extend(time_rounds(&series, opts, progress, "GPU", |name, p| frame(renderer, name, p))?);
            renderer.set_empty_space_skipping(true);
            renderer.stream_bricks(volume, &base)?;
            gpu_bytes = renderer.gpu_bytes();
            renderer.render(&base)?.image
        }
        (None, Some(prepared)) => crate::reference::render_prepared(volume, prepared, &tf, &plan),
        (None, None) => unreachable!("prepared whenever there is no GPU"),
    };
    let coverage =
        image.pixels().filter(|p| p.0 != [0, 0, 0, 255]).count() as f64 / (config.width * config.height) as f64;
    if let (true, Some(prepared)) = (cpu, &prepared) {
        let mut series = wanted(series(base, default_spacing), opts, "cpu_");
        series.retain(|(name, _)| !name.ends_with(EVERY_SAMPLE));
        let draw = |_: &str, p: &FrameParams| {
            let start = Instant::now();
            crate::reference::render_prepared(volume, prepared, &tf, &FramePlan::for_volume(volume, p));
            Ok(start.elapsed())
        };
        timings.extend(time_rounds(&series, opts, progress, "CPU", draw)?);
    }
    let mdos_default = match (opts.auto_uses_gpu && gpu.is_some(), cpu) {
        (true, _) => Some("mdos"),
        (false, true) => Some("cpu_mdos"),
        (false, false) => None,
    };
    let mut plan_us: Vec<f64> = (0..50)
        .map(|i| {
            let mut p = FrameParams { mode: Mode::Mdos, ..base };
            p.light.rotation_rad += (i as f64).to_radians();
            let start = Instant::now();
            let plan = FramePlan::for_volume(volume, &p);
            let us = start.elapsed().as_secs_f64() * 1e6;
            drop(plan);
            us
        })
        .collect();
    plan_us.sort_by(f64::total_cmp);
    Ok(ConfigResult {
        config: *config,
        slices,
        plan_after_light_move_us: median(&plan_us),
        coverage,
        timings,
        mdos_default,
        gpu_bytes,
        cpu_prepare_ms,
    })
}

/// The series `opts` asks for, named with `prefix`.
fn wanted(series: Vec<(&'static str, Frames)>, opts: &BenchOptions, prefix: &str) -> Vec<(String, Frames)> {
    series.into_iter().map(|(name, f)| (format!("{prefix}{name}"), f)).filter(|(name, _)| opts.wants(name)).collect()
}

/// Times `series` round-robin with `draw`, which returns a frame's time.
fn time_rounds(
    series: &[(String, Frames)],
    opts: &BenchOptions,
    progress: &mut dyn FnMut(&str),
    backend: &str,
    mut draw: impl FnMut(&str, &FrameParams) -> Result<Duration, RenderError>,
) -> Result<Vec<Timing>, RenderError> {
    let mut first = vec![Duration::ZERO; series.len()];
    let mut times = vec![Vec::with_capacity(opts.frames); series.len()];
    let rounds = opts.warmup.max(1) + opts.frames;
    for round in 0..rounds {
        if series.is_empty() {
            break;
        }
        progress(&format!("{backend} round {}/{rounds}", round + 1));
        for (n, (name, f)) in series.iter().enumerate() {
            let t = draw(name, &f(round))?;
            if round == 0 {
                first[n] = t;
            }
            if round >= opts.warmup.max(1) {
                times[n].push(t);
            }
        }
    }
    Ok(series.iter().zip(first).zip(&times).map(|(((name, _), first), t)| Timing::of(name, first, t)).collect())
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
