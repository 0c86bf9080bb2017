//! `penumbra bench`: frame times of every mode, ratios from one run.

use super::input::InputArgs;
use anyhow::{Result, bail};
use clap::Args;
use penumbra::bench::{self, BenchConfig, BenchOptions, ConfigResult};
use penumbra::geometry::Camera;
use penumbra::phantom::PhantomKind;
use penumbra::render::{AdapterPreference, BackendChoice, GpuContext, Renderer};
use serde_json::json;

#[derive(Args)]
pub struct BenchArgs {
    /// Print one JSON object instead of a table.
    #[arg(long)]
    json: bool,
    /// Timed frames per mode (the camera turns 1° per frame; the light, for mdos_light_moving).
    #[arg(long, default_value_t = 10)]
    frames: usize,
    /// Untimed frames before each series.
    #[arg(long, default_value_t = 2)]
    warmup: usize,
    /// auto (the GPU path, when there is an adapter, and the CPU renderer:
    /// `mdos_default` is the one `auto` draws with), gpu or cpu (that one only).
    #[arg(long, default_value_t = BackendChoice::Auto)]
    backend: BackendChoice,
    /// gecko or foot; all built-in configurations by default.
    #[arg(long)]
    config: Option<ConfigName>,
    /// Only these series (slicing, dos, mdos, phong, raycast, mip,
    /// mdos_light_moving, mdos_back_light, mdos_interactive; cpu_ before any of them for the
    /// CPU renderer's; slicing_every_sample and mdos_every_sample: the GPU
    /// path without empty-space skipping), comma-separated.
    #[arg(long, value_delimiter = ',')]
    only: Vec<String>,
    /// Benchmark a file instead (768×407, anterior view).
    #[arg(long = "input", num_args = 1.., value_name = "PATH")]
    input: Vec<std::path::PathBuf>,
    /// The GPU memory the volume may take (as `render --gpu-memory`):
    /// frame times and `gpu_memory_bytes` within that budget.
    #[arg(long, value_name = "SIZE", value_parser = penumbra::io::parse_bytes)]
    gpu_memory: Option<u64>,
}

/// `bench --config`: one of the built-in configurations.
#[derive(Clone, Copy, clap::ValueEnum)]
pub enum ConfigName {
    Gecko,
    Foot,
}

impl ConfigName {
    fn name(self) -> &'static str {
        match self {
            ConfigName::Gecko => "gecko",
            ConfigName::Foot => "foot",
        }
    }
}

fn configs(args: &BenchArgs) -> Vec<BenchConfig> {
    BenchConfig::builtin().into_iter().filter(|c| args.config.is_none_or(|n| n.name() == c.name)).collect()
}

/// The volumes to time: the given file, else the built-in configurations chosen.
fn jobs(args: &BenchArgs) -> Result<Vec<(BenchConfig, penumbra::volume::Volume)>> {
    let mut jobs: Vec<(BenchConfig, penumbra::volume::Volume)> = Vec::new();
    if !args.input.is_empty() {
        let input = InputArgs { paths: args.input.clone(), ..InputArgs::none() };
        let volume = input.load()?;
        let d = volume.dims();
        let config = BenchConfig {
            name: "input",
            description: "the given volume, anterior view, 768×407",
            phantom: PhantomKind::GeckoLike,
            dims: d,
            width: 768,
            height: 407,
            camera: Camera::default(),
        };
        jobs.push((config, volume));
    } else {
        for c in configs(args) {
            let v = c.volume();
            jobs.push((c, v));
        }
    }
    Ok(jobs)
}

pub fn run(args: BenchArgs) -> Result<()> {
    let ctx = match args.backend {
        BackendChoice::Cpu => None,
        BackendChoice::Gpu => Some(GpuContext::headless(AdapterPreference::HighPerformance)?),
        BackendChoice::Auto => GpuContext::headless(AdapterPreference::HighPerformance).ok(),
    };
    let adapter = ctx.as_ref().map_or("none".to_string(), GpuContext::describe);
    let driver = ctx.as_ref().map(|c| c.info.driver.clone());
    let device_type = ctx.as_ref().map(|c| format!("{:?}", c.info.device_type));
    let auto_uses_gpu = ctx.as_ref().is_some_and(|c| !c.is_software());
    let link = match &ctx {
        Some(c) => viewer_link(c)?,
        None => Vec::new(),
    };
    let mut renderer = ctx.map(Renderer::new);
    if let Some(r) = renderer.as_mut() {
        r.set_volume_budget(args.gpu_memory);
    }
    let cpu = args.backend != BackendChoice::Gpu;
    let opts = BenchOptions { warmup: args.warmup, frames: args.frames.max(1), only: args.only.clone(), auto_uses_gpu };
    let jobs = jobs(&args)?;
    if jobs.is_empty() {
        bail!("no configuration selected");
    }
    eprintln!("adapter: {adapter}");
    let mut results = Vec::new();
    let mut reslices = Vec::new();
    for (config, volume) in &jobs {
        eprintln!("{}: {}", config.name, config.description);
        let mut progress = |name: &str| eprintln!("  {name}");
        results.push(bench::run(renderer.as_mut(), cpu, config, volume, &opts, &mut progress)?);
        reslices.push((config.name, reslice_costs(renderer.as_mut(), volume)?));
    }
    let rss = bench::peak_rss_bytes();
    if args.json {
        let configs: Vec<_> = results.iter().map(config_json).collect();
        let out = json!({
            "adapter": adapter,
            "cpu_threads": rayon::current_num_threads(),
            "driver": driver,
            "device_type": device_type,
            "frames": opts.frames,
            "configs": configs,
            "viewer_link": link,
            "viewer_reslice": reslices.iter().map(|(name, r)| json!({ "config": name, "slices": r })).collect::<Vec<_>>(),
            "host_peak_rss_bytes": rss,
        });
        println!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        println!("adapter: {adapter}");
        for r in &results {
            print_table(r);
        }
        for (name, costs) in &reslices {
            for r in costs {
                let gpu = r.gpu_ms.map_or("n/a".into(), |ms| format!("{ms:.1} ms"));
                println!("{name}: MPR {} at {}×{}: CPU {:.1} ms, GPU {gpu}", r.what, r.width, r.height, r.cpu_ms);
            }
        }
        for l in &link {
            println!(
                "viewer link at {}×{}: read back {:.2} ms + upload {:.2} ms + egui image {:.2} ms",
                l.cost.width, l.cost.height, l.cost.read_back_ms, l.cost.upload_ms, l.to_egui_image_ms
            );
        }
        if let Some(rss) = rss {
            println!("host peak RSS: {}", penumbra::io::human_bytes(rss));
        }
    }
    Ok(())
}

/// An MPR view's slice as the viewer asks for it, drawn on the CPU and on
/// the GPU (the viewer's render thread picks the faster, docs/architecture.md).
#[derive(serde::Serialize)]
struct ResliceCost {
    what: &'static str,
    width: u32,
    height: u32,
    cpu_ms: f64,
    gpu_ms: Option<f64>,
}

/// The median of `rounds` timings of `f`, ms.
fn median_ms(rounds: usize, mut f: impl FnMut() -> Result<()>) -> Result<f64> {
    let mut times = Vec::new();
    for _ in 0..rounds {
        let start = std::time::Instant::now();
        f()?;
        times.push(start.elapsed().as_secs_f64() * 1000.0);
    }
    times.sort_by(f64::total_cmp);
    Ok(times[times.len() / 2])
}

/// An axial slice through the centre at the slice views' size in a
/// 1440×900 window, plain and as a 10 mm MIP slab.
fn reslice_costs(mut renderer: Option<&mut Renderer>, volume: &penumbra::volume::Volume) -> Result<Vec<ResliceCost>> {
    use penumbra::mpr::{LinkedCursor, Orientation, ResliceRequest, Slab, SlabMode};
    let (width, height) = VIEWER_3D_SIZES[0];
    let cursor = LinkedCursor::centred(volume.dims(), volume.world_from_index());
    let geometry = cursor.view(Orientation::Axial, volume.dims(), volume.world_from_index(), (width, height));
    let slab = Slab { thickness_mm: 10.0, mode: SlabMode::Mip };
    [("axial slice", None), ("axial 10 mm MIP slab", Some(slab))]
        .into_iter()
        .map(|(what, slab)| {
            let request = ResliceRequest { geometry, slab, clipping: Default::default() };
            let cpu_ms = median_ms(7, || {
                std::hint::black_box(penumbra::mpr::reslice(volume, &request));
                Ok(())
            })?;
            // Slices come from the GPU only where it holds every voxel (not bricks, not a copy).
            let gpu_ms = match renderer.as_deref_mut().filter(|r| r.holds_volume_exactly()) {
                Some(r) => Some(median_ms(7, || {
                    std::hint::black_box(r.reslice(&request)?);
                    Ok(())
                })?),
                None => None,
            };
            Ok(ResliceCost { what, width, height, cpu_ms, gpu_ms })
        })
        .collect()
}

/// What the viewer pays to show a GPU frame, at the 3D view's size in a
/// 1440×900 window (a quarter of the 2×2 layout, and maximised).
#[derive(serde::Serialize)]
struct ViewerLink {
    #[serde(flatten)]
    cost: penumbra::render::link_cost::LinkCost,
    /// The frame turned into egui's image (both backends pay this).
    to_egui_image_ms: f64,
}

/// The 3D view of a 1440×900 window (from `view --screenshot`): a quarter
/// of the central panel in the 2×2 layout, and the panel maximised.
const VIEWER_3D_SIZES: [(u32, u32); 2] = [(477, 414), (971, 836)];

fn viewer_link(ctx: &GpuContext) -> Result<Vec<ViewerLink>> {
    VIEWER_3D_SIZES
        .iter()
        .map(|&(w, h)| {
            let cost = penumbra::render::link_cost::measure(ctx, w, h, 9)?;
            let frame = image::RgbaImage::from_pixel(w, h, image::Rgba([90, 120, 150, 200]));
            let to_egui_image_ms = median_ms(9, || {
                std::hint::black_box(egui::ColorImage::from_rgba_unmultiplied(
                    [w as usize, h as usize],
                    frame.as_raw(),
                ));
                Ok(())
            })?;
            Ok(ViewerLink { cost, to_egui_image_ms })
        })
        .collect()
}

fn config_json(r: &ConfigResult) -> serde_json::Value {
    let timing = |t: &penumbra::bench::Timing| json!({ "median_ms": t.median_ms, "min_ms": t.min_ms, "first_ms": t.first_ms, "frames": t.frames });
    let mut modes: serde_json::Map<String, serde_json::Value> =
        r.timings.iter().map(|t| (t.name.clone(), timing(t))).collect();
    if let Some(t) = r.mdos_default.and_then(|name| r.timing(name)) {
        let mut default = timing(t);
        default["backend"] = json!(if t.name.starts_with("cpu_") { "cpu" } else { "gpu" });
        modes.insert("mdos_default".into(), default);
    }
    json!({
        "name": r.config.name,
        "description": r.config.description,
        "dims": r.config.dims,
        "viewport": [r.config.width, r.config.height],
        "slices": r.slices,
        "coverage": r.coverage,
        "modes": modes,
        "ratios": {
            "mdos_over_slicing": r.mdos_over_slicing(),
            "light_moving_over_static": r.light_moving_over_static(),
            "raycast_over_slicing": r.raycast_over_slicing(),
            "interactive_over_full": r.interactive_over_full(),
            "back_light_over_front": r.back_light_over_front(),
            "slicing_every_sample_over_skipping": r.every_sample_over_skipping("slicing"),
            "mdos_every_sample_over_skipping": r.every_sample_over_skipping("mdos"),
            "cpu_mdos_over_slicing": r.cpu_ratio("mdos", "slicing"),
            "cpu_light_moving_over_static": r.cpu_ratio("mdos_light_moving", "mdos"),
            "cpu_interactive_over_full": r.cpu_ratio("mdos_interactive", "mdos"),
            "cpu_back_light_over_front": r.cpu_ratio("mdos_back_light", "mdos"),
        },
        "gpu_memory_bytes": r.gpu_bytes,
        "cpu_prepare_ms": r.cpu_prepare_ms,
        "plan_after_light_move_us": r.plan_after_light_move_us,
    })
}

fn print_table(r: &ConfigResult) {
    let c = &r.config;
    println!(
        "\n{} — {}×{}×{} at {}×{}, {} slices, coverage {:.0} %, GPU memory {}",
        c.name,
        c.dims[0],
        c.dims[1],
        c.dims[2],
        c.width,
        c.height,
        r.slices,
        r.coverage * 100.0,
        penumbra::io::human_bytes(r.gpu_bytes)
    );
    println!("  {:<20} {:>10} {:>10} {:>10} {:>7}", "mode", "median ms", "min ms", "first ms", "frames");
    for t in &r.timings {
        println!("  {:<20} {:>10.1} {:>10.1} {:>10.1} {:>7}", t.name, t.median_ms, t.min_ms, t.first_ms, t.frames);
    }
    if let Some(name) = r.mdos_default {
        println!("  mdos_default is {name} (the backend auto draws with)");
    }
    if let Some(ms) = r.cpu_prepare_ms {
        println!("  CPU renderer's per-volume preparation (brick ranges): {ms:.0} ms, once per volume");
    }
    println!("  frame plan after a light move (kernel rebuilt): {:.0} µs", r.plan_after_light_move_us);
    let f = |v: Option<f64>| v.map_or("n/a".to_string(), |x| format!("{x:.3}"));
    println!(
        "  GPU: mdos/slicing {}   light moving/static {}   back light/front {}   raycast/slicing {}   interactive/full {}",
        f(r.mdos_over_slicing()),
        f(r.light_moving_over_static()),
        f(r.back_light_over_front()),
        f(r.raycast_over_slicing()),
        f(r.interactive_over_full())
    );
    println!(
        "  CPU: mdos/slicing {}   light moving/static {}   back light/front {}   interactive/full {}",
        f(r.cpu_ratio("mdos", "slicing")),
        f(r.cpu_ratio("mdos_light_moving", "mdos")),
        f(r.cpu_ratio("mdos_back_light", "mdos")),
        f(r.cpu_ratio("mdos_interactive", "mdos"))
    );
}
