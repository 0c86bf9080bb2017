//! `penumbra render`: one frame, headless, to PNG.

use super::clipping::ClipArgs;
use super::input::{InputArgs, parse_image_size, parse_size};
use anyhow::{Result, bail};
use clap::Args;
use penumbra::frame::{FrameParams, FramePlan, Mode};
use penumbra::geometry::{Camera, Projection};
use penumbra::io::human_bytes;
use penumbra::phantom::PhantomKind;
use penumbra::preset::Preset;
use penumbra::render::{BackendChoice, Chosen, GpuContext, RenderError, Renderer};
use penumbra::transfer::TransferFunction;
use penumbra::volume::Volume;
use std::time::Instant;

#[derive(Args)]
pub struct RenderArgs {
    #[command(flatten)]
    input: OptionalInput,
    /// Render a built-in phantom instead of a file.
    #[arg(long, conflicts_with = "paths")]
    phantom: Option<PhantomKind>,
    /// Phantom size: N or X,Y,Z.
    #[arg(long, value_parser = parse_size, requires = "phantom")]
    phantom_size: Option<[usize; 3]>,
    /// A preset by name (`penumbra presets list`) or a preset file: transfer
    /// function, mode, shading, light and slice spacing. Flags below override it.
    #[arg(long)]
    preset: Option<String>,
    /// mdos, dos, slicing, phong, raycast or mip (default: the preset's, else mdos).
    #[arg(long)]
    mode: Option<Mode>,
    /// Light cone half-angle θ, 0–89 (default 37).
    #[arg(long, value_parser = angle_parser(0.0, 89.0))]
    aperture_deg: Option<f64>,
    /// Light tilt α from the direction towards the viewer, 0–180: past 90 the
    /// light is behind the volume, for back and rim light (default 37).
    #[arg(long, value_parser = angle_parser(0.0, 180.0))]
    tilt_deg: Option<f64>,
    /// Light direction on screen, counter-clockwise from the right (default 135 = top-left).
    #[arg(long, allow_negative_numbers = true)]
    rotation_deg: Option<f64>,
    /// camera: the light moves with the view; patient: tilt and rotation are
    /// taken in the anterior view and the light stays with the patient.
    #[arg(long)]
    light: Option<LightArg>,
    /// linear or gaussian kernel fall-off (default linear).
    #[arg(long)]
    falloff: Option<FalloffArg>,
    #[command(flatten)]
    clipping: ClipArgs,
    /// Gradient-weighted specular highlights on surfaces (homogeneous and
    /// speckled regions stay matte), optionally with the specular strength
    /// (default the preset's, else 0.2); 0 turns them off.
    #[arg(long, num_args = 0..=1, value_name = "STRENGTH")]
    specular: Option<Option<f32>>,
    /// Distance between slices (default half the smallest voxel spacing).
    #[arg(long)]
    slice_spacing_mm: Option<f64>,
    /// Image size, WIDTHxHEIGHT.
    #[arg(long, default_value = "768x407", value_parser = parse_image_size)]
    size: (u32, u32),
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    azimuth_deg: f64,
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    elevation_deg: f64,
    #[arg(long, default_value_t = 1.0)]
    zoom: f64,
    /// Perspective projection with this vertical field of view (default orthographic).
    #[arg(long)]
    perspective_deg: Option<f64>,
    /// black, white, transparent, #rrggbb or r,g,b in 0..1.
    #[arg(long, default_value = "black", value_parser = parse_background)]
    background: [f32; 4],
    #[command(flatten)]
    out: super::output::ImageOutput,
}

/// `--light`: which frame the light's tilt and rotation are taken in.
#[derive(Clone, Copy, clap::ValueEnum)]
enum LightArg {
    Camera,
    Patient,
}

impl LightArg {
    fn frame(self) -> penumbra::preset::LightFrameName {
        match self {
            LightArg::Camera => penumbra::preset::LightFrameName::Camera,
            LightArg::Patient => penumbra::preset::LightFrameName::Patient,
        }
    }
}

/// `--falloff`: the light kernel's fall-off across the cone.
#[derive(Clone, Copy, clap::ValueEnum)]
enum FalloffArg {
    Linear,
    Gaussian,
}

impl FalloffArg {
    fn falloff(self) -> penumbra::shading::Falloff {
        match self {
            FalloffArg::Linear => penumbra::shading::Falloff::Linear,
            FalloffArg::Gaussian => penumbra::shading::Falloff::Gaussian,
        }
    }
}

/// The input of `render`: files are optional when a phantom is given.
#[derive(Args)]
struct OptionalInput {
    #[command(flatten)]
    inner: InputArgs,
}

fn parse_background(s: &str) -> Result<[f32; 4], String> {
    match s {
        "black" => return Ok([0.0, 0.0, 0.0, 1.0]),
        "white" => return Ok([1.0, 1.0, 1.0, 1.0]),
        "transparent" => return Ok([0.0, 0.0, 0.0, 0.0]),
        _ => {}
    }
    if let Some(hex) = s.strip_prefix('#')
        && hex.len() == 6
        && let Ok(v) = u32::from_str_radix(hex, 16)
    {
        let c = |shift: u32| ((v >> shift) & 0xff) as f32 / 255.0;
        return Ok([c(16), c(8), c(0), 1.0]);
    }
    let parts: Vec<f32> = s.split(',').filter_map(|p| p.trim().parse().ok()).collect();
    match parts.as_slice() {
        [r, g, b] if [r, g, b].iter().all(|v| (0.0..=1.0).contains(*v)) => Ok([*r, *g, *b, 1.0]),
        _ => Err(format!("'{s}': use black, white, transparent, #rrggbb or r,g,b in 0..1")),
    }
}

impl RenderArgs {
    fn volume(&self) -> Result<Volume> {
        match self.phantom {
            Some(kind) => Ok(kind.generate(self.phantom_size.unwrap_or(kind.default_dims()))),
            None if self.input.inner.paths.is_empty() => bail!("give a volume to render, or --phantom KIND"),
            None => self.input.inner.load(),
        }
    }

    /// The frame: defaults, then the preset, then the flags given.
    fn params(&self, preset: Option<&Preset>, volume: &Volume) -> Result<FrameParams> {
        let camera = Camera {
            azimuth_rad: self.azimuth_deg.to_radians(),
            elevation_rad: self.elevation_deg.to_radians(),
            zoom: self.zoom,
            projection: match self.perspective_deg {
                Some(fov) => Projection::Perspective { fov_y_rad: fov.to_radians() },
                None => Projection::Orthographic,
            },
            ..Default::default()
        };
        let base = FrameParams {
            width: self.size.0,
            height: self.size.1,
            camera,
            background: self.background,
            ..Default::default()
        };
        let mut light = preset.map(|p| p.light.clone()).unwrap_or_default();
        light.aperture_deg = self.aperture_deg.unwrap_or(light.aperture_deg);
        light.tilt_deg = self.tilt_deg.unwrap_or(light.tilt_deg);
        light.rotation_deg = self.rotation_deg.unwrap_or(light.rotation_deg);
        light.frame = self.light.map_or(light.frame, LightArg::frame);
        light.falloff = self.falloff.map_or(light.falloff, FalloffArg::falloff);
        let mut params = match preset {
            Some(p) => p.apply(base, volume.spacing_mm().min_element()),
            None => base,
        };
        params.clipping = self.clipping.apply(params.clipping, volume.dims())?;
        match self.specular {
            Some(Some(strength)) if !(0.0..=10.0).contains(&strength) => {
                bail!("--specular {strength}: give a strength in 0..=10")
            }
            Some(Some(strength)) => {
                params.gradient_specular = strength > 0.0;
                params.shading.specular = strength;
            }
            Some(None) => params.gradient_specular = true,
            None => {}
        }
        (params.light, params.falloff) = light.to_light();
        if let Some(mode) = self.mode {
            params.mode = mode;
        }
        if let Some(d) = self.slice_spacing_mm {
            params.slice_spacing_mm = Some(d);
        }
        Ok(params)
    }
}

/// `gpu` on the GPU `backend` chooses (penumbra::render::choose) with
/// `volume` uploaded, or `cpu` when it chooses the CPU renderer or the GPU
/// fails on the way (upload, a lost device): the job is finished either
/// way, and stderr says which renderer did it and why.
pub fn gpu_or_cpu<T>(
    backend: BackendChoice,
    gpu_memory: Option<u64>,
    volume: &Volume,
    tf: Option<&TransferFunction>,
    gpu: impl FnOnce(&mut Renderer) -> Result<T, RenderError>,
    cpu: impl FnOnce() -> T,
) -> T {
    match penumbra::render::choose(backend) {
        Chosen::Gpu(ctx) => {
            eprintln!("backend: GPU, {}", ctx.describe());
            let run = || gpu_renderer(*ctx, volume, gpu_memory, tf).and_then(|mut r| gpu(&mut r));
            match penumbra::render::contained(run) {
                Ok(done) => return done,
                Err(e) => {
                    eprintln!("warning: the GPU failed ({e}); finishing on the CPU");
                    eprintln!("backend: {}", Chosen::Cpu { why: format!("the GPU failed: {e}") }.describe());
                }
            }
        }
        cpu @ Chosen::Cpu { .. } => eprintln!("backend: {}", cpu.describe()),
    }
    cpu()
}

/// A renderer with `volume` uploaded within `gpu_memory`, the transfer
/// function set first (a volume over the budget keeps the bricks it shows).
fn gpu_renderer(
    ctx: GpuContext,
    volume: &Volume,
    gpu_memory: Option<u64>,
    tf: Option<&TransferFunction>,
) -> Result<Renderer, RenderError> {
    let mut renderer = Renderer::new(ctx);
    renderer.set_volume_budget(gpu_memory);
    if let Some(tf) = tf {
        renderer.set_transfer_function(tf, volume.value_range());
    }
    for w in renderer.set_volume(volume)? {
        eprintln!("warning: {w}");
    }
    if penumbra::render::simulate_gpu_loss() {
        renderer.lose_device();
    }
    Ok(renderer)
}

fn cpu(volume: &Volume, tf: &TransferFunction, plan: &FramePlan) -> (image::RgbaImage, std::time::Duration) {
    let start = Instant::now();
    let image = penumbra::reference::render(volume, tf, plan);
    (image, start.elapsed())
}

impl RenderArgs {
    /// The volume, the frame and the transfer function the flags ask for;
    /// warnings and the preset on stderr.
    pub(super) fn scene(&self) -> Result<(Volume, FrameParams, TransferFunction)> {
        let volume = self.volume()?;
        for w in volume.warnings() {
            eprintln!("warning: {w}");
        }
        let preset = self.preset.as_deref().map(super::presets::resolve).transpose()?;
        if let Some(p) = &preset {
            eprintln!("preset: {} ({})", p.name, p.modality.name());
        }
        let params = self.params(preset.as_ref(), &volume)?;
        let tf = match &preset {
            Some(p) => p.transfer_function(),
            None => TransferFunction::default_for(volume.modality(), volume.value_range()),
        };
        Ok((volume, params, tf))
    }

    pub(super) fn output(&self) -> &super::output::ImageOutput {
        &self.out
    }

    /// How the input is loaded (the memory ceiling among it).
    pub(super) fn input(&self) -> &InputArgs {
        &self.input.inner
    }
}

pub fn run(args: RenderArgs) -> Result<()> {
    args.out.check_free()?;
    let (volume, params, tf) = args.scene()?;
    let plan = FramePlan::for_volume(&volume, &params);
    for w in &plan.warnings {
        eprintln!("warning: {w}");
    }
    let (image, elapsed) = gpu_or_cpu(
        args.out.backend,
        args.out.gpu_memory,
        &volume,
        Some(&tf),
        |renderer| {
            renderer.set_transfer_function(&tf, volume.value_range());
            if let Some(bricks) = renderer.stream_bricks(&volume, &params)? {
                eprintln!("for this view: {bricks}");
            }
            let frame = renderer.render(&params)?;
            let budget = args.out.gpu_memory.map_or(String::new(), |b| format!(" of the {} budget", human_bytes(b)));
            eprintln!(
                "GPU memory: {} (the volume {}{budget}; targets and tables {})",
                human_bytes(renderer.gpu_bytes()),
                human_bytes(renderer.volume_bytes()),
                human_bytes(renderer.gpu_bytes() - renderer.volume_bytes())
            );
            Ok((frame.image, frame.gpu_time))
        },
        || cpu(&volume, &tf, &plan),
    );
    eprintln!(
        "{} {}×{}: {} slices, frame {:.1} ms",
        params.mode,
        params.width,
        params.height,
        plan.slice_count,
        elapsed.as_secs_f64() * 1000.0
    );
    args.out.write(&image)
}

/// Parses degrees within `lo..=hi`, naming the range when they are not.
fn angle_parser(lo: f64, hi: f64) -> impl Fn(&str) -> Result<f64, String> + Clone {
    move |s: &str| {
        let v: f64 = s.trim().parse().map_err(|_| format!("'{s}' is not a number of degrees"))?;
        if (lo..=hi).contains(&v) { Ok(v) } else { Err(format!("{v}° is outside {lo}–{hi}°")) }
    }
}
