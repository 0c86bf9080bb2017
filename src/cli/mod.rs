//! Command-line interface: the viewer (no arguments, or `view`), `info`,
//! `phantom`, `convert`, `render`, `slice`, `bench`, `presets`, `validate`,
//! `movie`, `pacs`.

mod bench;
mod clipping;
mod info;
mod input;
mod movie;
mod output;
mod pacs;
mod presets;
mod progress;
mod render;
mod slice;
mod validate;

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};
use penumbra::io::{self, SaveFormat};
use penumbra::phantom::PhantomKind;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "penumbra",
    version,
    about = "CT and 3D ultrasound volume viewer with multidirectional occlusion shading"
)]
struct Cli {
    /// Without a command, the viewer opens on the built-in phantom.
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Open the desktop viewer (on a built-in phantom without a path).
    View(ViewArgs),
    /// Print a volume's geometry, voxel type, value range and warnings.
    Info(info::InfoArgs),
    /// Write a synthetic volume (NRRD, MetaImage or NIfTI).
    Phantom(PhantomArgs),
    /// Convert any loadable input to NRRD, MetaImage, NIfTI or a DICOM series.
    Convert(ConvertArgs),
    /// Render one frame headless to PNG.
    Render(Box<render::RenderArgs>),
    /// A turntable or light sweep as an animated GIF or PNG.
    Movie(Box<movie::MovieArgs>),
    /// Time every mode on built-in configurations (or a file).
    Bench(bench::BenchArgs),
    /// List, show, export and import transfer-function presets.
    Presets(presets::PresetsArgs),
    /// One MPR slice or slab (axial, coronal, sagittal, oblique) to PNG.
    Slice(Box<slice::SliceArgs>),
    /// MDOS's shadows against an independent reference of its optical model.
    Validate(validate::ValidateArgs),
    /// Search a PACS over DICOMweb; open a series by its URL in any command.
    Pacs(pacs::PacsArgs),
}

#[derive(Args)]
struct PhantomArgs {
    /// shepp-logan, shadow-scene, ultrasound or gecko-like.
    kind: PhantomKind,
    /// Voxels per axis: N (a cube) or X,Y,Z. Default 128³ (gecko-like: 512×512×88).
    #[arg(long, value_parser = input::parse_size)]
    size: Option<[usize; 3]>,
    /// Output file: .nrrd (gzip), .mha (zlib), .nii, .nii.gz or .dcm (one
    /// enhanced multi-frame DICOM image).
    #[arg(short, long)]
    output: PathBuf,
    /// Replace an existing output file.
    #[arg(long)]
    force: bool,
    /// ultrasound only: N time points of one heartbeat a second (the
    /// cavity's radii × 1 + 0.2 sin(2π t/N)), a 4D NRRD, MetaImage or NIfTI.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u16).range(2..=256))]
    time_points: Option<u16>,
}

#[derive(Args)]
struct ConvertArgs {
    #[command(flatten)]
    input: input::InputArgs,
    /// Output: a .nrrd, .mha, .nii, .nii.gz or .dcm (enhanced multi-frame
    /// DICOM) file, or a folder of DICOM slices with --format dicom.
    #[arg(short, long)]
    output: PathBuf,
    /// Output format; by default from the output's extension.
    #[arg(long)]
    format: Option<FormatArg>,
    /// Replace an existing output.
    #[arg(long)]
    force: bool,
    /// A 4D input's time points A to B into a 4D file or DICOM series
    /// (default all of them; --time-point writes one as 3D).
    #[arg(long, value_name = "A..B", conflicts_with = "time_point", value_parser = input::parse_time_range)]
    time_range: Option<std::ops::RangeInclusive<usize>>,
}

pub fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command.unwrap_or(Command::View(ViewArgs::default())) {
        Command::View(args) => view(args),
        Command::Info(args) => info::run(args),
        Command::Phantom(args) => phantom(args),
        Command::Convert(args) => convert(args),
        Command::Render(args) => render::run(*args),
        Command::Movie(args) => movie::run(*args),
        Command::Bench(args) => bench::run(args),
        Command::Presets(args) => presets::run(args),
        Command::Slice(args) => slice::run(*args),
        Command::Validate(args) => validate::run(args),
        Command::Pacs(args) => pacs::run(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("penumbra: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

#[derive(Args, Default)]
struct ViewArgs {
    /// A DICOM folder or files, a volume file, an OME-Zarr store, or a URL
    /// (a DICOMweb series or an OME-Zarr store).
    paths: Vec<PathBuf>,
    /// Save a screenshot of the whole window to FILE once the views are drawn, and exit.
    #[arg(long, value_name = "FILE")]
    screenshot: Option<PathBuf>,
    /// With --screenshot: frames to draw first.
    #[arg(long, default_value_t = 3, requires = "screenshot")]
    frames: u32,
    /// With --screenshot: replace an existing file.
    #[arg(long, requires = "screenshot")]
    force: bool,
    /// A preset by name or file, applied once the volume is loaded.
    #[arg(long)]
    preset: Option<String>,
    /// The largest decoded volume to accept (e.g. 6GiB); by default
    /// PENUMBRA_MAX_MEMORY, else 75 % of the memory available.
    #[arg(long, value_name = "SIZE", value_parser = io::parse_bytes)]
    max_memory: Option<u64>,
    /// auto, gpu or cpu, over the saved setting (auto: a hardware GPU, else
    /// the CPU renderer, faster than a software rasteriser).
    #[arg(long)]
    backend: Option<penumbra::render::BackendChoice>,
    /// The channel of a multi-channel image (OME-Zarr; 0-based).
    #[arg(long, value_name = "C")]
    channel: Option<usize>,
    /// The resolution level of a multiscale image (OME-Zarr; 0 = finest;
    /// default the finest that fits --max-memory).
    #[arg(long, value_name = "L")]
    level: Option<usize>,
    /// The GPU memory a volume may take (e.g. 2GiB): a larger one is drawn
    /// from bricks of the levels that fit. Default: what the adapter allows.
    #[arg(long, value_name = "SIZE", value_parser = io::parse_bytes)]
    gpu_memory: Option<u64>,
}

#[cfg(not(feature = "viewer"))]
fn view(_: ViewArgs) -> Result<()> {
    anyhow::bail!(
        "this penumbra was built without the viewer (cargo feature `viewer`); use `penumbra render` or `penumbra slice`"
    )
}

#[cfg(feature = "viewer")]
fn view(args: ViewArgs) -> Result<()> {
    if let Some(path) = &args.screenshot
        && path.exists()
        && !args.force
    {
        anyhow::bail!("{}: already exists (pass --force to overwrite)", path.display());
    }
    let preset = args.preset.as_deref().map(presets::resolve).transpose()?;
    penumbra::app::run(penumbra::app::ViewerOptions {
        paths: args.paths,
        screenshot: args.screenshot,
        frames: args.frames,
        preset,
        max_memory: args.max_memory,
        backend: args.backend,
        part: io::Part { channel: args.channel, level: args.level },
        gpu_memory: args.gpu_memory,
    })
}

/// `convert --format`.
#[derive(Clone, Copy, clap::ValueEnum)]
enum FormatArg {
    Nrrd,
    Mha,
    Nifti,
    /// A folder of single-frame DICOM files.
    Dicom,
    /// One enhanced multi-frame DICOM file.
    DicomMultiframe,
    /// An OME-Zarr 0.5 store (a folder) with a pyramid.
    OmeZarr,
}

fn save_format(path: &std::path::Path, explicit: Option<FormatArg>) -> Result<SaveFormat> {
    match explicit {
        Some(FormatArg::Nrrd) => Ok(SaveFormat::Nrrd),
        Some(FormatArg::Mha) => Ok(SaveFormat::MetaImage),
        Some(FormatArg::Nifti) => Ok(SaveFormat::Nifti),
        Some(FormatArg::Dicom) => Ok(SaveFormat::Dicom),
        Some(FormatArg::DicomMultiframe) => Ok(SaveFormat::DicomMultiframe),
        Some(FormatArg::OmeZarr) => Ok(SaveFormat::OmeZarr),
        None => SaveFormat::from_path(path).with_context(|| {
            format!(
                "{}: cannot tell the output format; use .nrrd, .mha, .nii, .nii.gz, .dcm or .ome.zarr, or --format dicom for a folder",
                path.display()
            )
        }),
    }
}

fn phantom(args: PhantomArgs) -> Result<()> {
    let format = save_format(&args.output, None)?;
    let dims = args.size.unwrap_or(args.kind.default_dims());
    if let Some(n) = args.time_points {
        return beating_phantom(&args, dims, n as usize, format);
    }
    let volume = args.kind.generate(dims);
    io::save(&volume, &args.output, format, args.force)?;
    let [x, y, z] = dims;
    eprintln!("wrote {} ({}, {x}×{y}×{z})", args.output.display(), args.kind.description());
    Ok(())
}

/// Every time point of a 4D input asked for (`--time-range`) into one 4D
/// file or DICOM series.
fn convert_time_points(
    args: &ConvertArgs,
    first: penumbra::volume::Volume,
    format: SaveFormat,
) -> Result<Vec<PathBuf>> {
    // A time step where the times are evenly spaced (NRRD has one spacing).
    let step = first.time().times_s.as_ref().and_then(|t| {
        let step = t.get(1)? - t.first()?;
        t.windows(2).all(|w| ((w[1] - w[0]) - step).abs() <= 1e-6 * step.abs().max(1.0)).then_some(step)
    });
    // Written from a copy of every time point: physical values (rescaled
    // input into a format without a rescale) or one multi-frame image.
    let copied = match format {
        SaveFormat::Dicom => false,
        SaveFormat::DicomMultiframe => true,
        // Physical values of a rescaled input, and the coarser levels (an
        // eighth and less of the finest).
        SaveFormat::OmeZarr => !first.rescale().is_identity(),
        SaveFormat::Nrrd | SaveFormat::MetaImage | SaveFormat::Nifti => !first.rescale().is_identity(),
    };
    let volumes = input::load_time_points(&args.input, first, args.time_range.as_ref(), copied)?;
    Ok(io::save_time_points(&volumes, step, &args.output, format, args.force)?)
}

/// `phantom ultrasound --time-points N`: a 4D NRRD or MetaImage of one heartbeat.
fn beating_phantom(args: &PhantomArgs, dims: [usize; 3], n: usize, format: SaveFormat) -> Result<()> {
    if args.kind != PhantomKind::Ultrasound {
        anyhow::bail!("--time-points: only the ultrasound phantom beats (its cavity); {} is static", args.kind);
    }
    let scene = penumbra::phantom::UltrasoundScene::default();
    let volumes: Vec<_> = (0..n).map(|t| scene.beating(t, n).generate(dims)).collect();
    io::save_time_points(&volumes, Some(1.0 / n as f64), &args.output, format, args.force)?;
    let [x, y, z] = dims;
    eprintln!(
        "wrote {} ({}, {x}×{y}×{z}, {n} time points of a 1 s heartbeat)",
        args.output.display(),
        args.kind.description()
    );
    Ok(())
}

fn convert(args: ConvertArgs) -> Result<()> {
    let format = save_format(&args.output, args.format)?;
    let volume = args.input.load()?;
    let four_d = volume.time().count > 1 && args.input.time_point.is_none();
    for w in volume.warnings() {
        eprintln!("warning: {w}");
    }
    // The loaded time point moves into the 4D output's, not copied.
    let files = match four_d {
        true => convert_time_points(&args, volume, format)?,
        false => io::save(&volume, &args.output, format, args.force)?,
    };
    match files.as_slice() {
        [one] => eprintln!("wrote {}", one.display()),
        many => eprintln!("wrote {} files to {}", many.len(), args.output.display()),
    }
    Ok(())
}
