//! `penumbra slice`: one MPR slice or slab, headless, to PNG, with the
//! orientation letters and a scale bar burnt in.

use super::clipping::ClipArgs;
use super::input::{InputArgs, parse_image_size, parse_size};
use anyhow::{Result, bail};
use clap::Args;
use glam::{DAffine3, DVec3};
use penumbra::io::omezarr::{Location, Store};
use penumbra::mpr::{
    Orientation, ResliceRequest, Slab, SlabMode, SliceColouring, SliceGeometry, annotate, colourize,
    nearest_index_axis, plane_region, reslice, slice_step_mm,
};
use penumbra::phantom::PhantomKind;
use penumbra::transfer::{CT_WINDOWS, WindowLevel};
use penumbra::volume::Volume;

#[derive(Args)]
pub struct SliceArgs {
    #[command(flatten)]
    input: InputArgs,
    /// Slice a built-in phantom instead of a file.
    #[arg(long, conflicts_with = "paths")]
    phantom: Option<PhantomKind>,
    /// Phantom size: N or X,Y,Z.
    #[arg(long, value_parser = parse_size, requires = "phantom")]
    phantom_size: Option<[usize; 3]>,
    /// axial, coronal, sagittal or oblique:nx,ny,nz (normal in patient LPS).
    #[arg(long, default_value = "axial", allow_hyphen_values = true)]
    plane: Orientation,
    /// Where the plane lies, in patient mm: z for axial (superior +), y for
    /// coronal (posterior +), x for sagittal (left +), n·p for oblique.
    /// Default: through the volume's centre.
    #[arg(long, allow_negative_numbers = true, conflicts_with = "index")]
    at_mm: Option<f64>,
    /// Where the plane lies, as a voxel index along the volume axis nearest
    /// to the plane's normal (0-based).
    #[arg(long)]
    index: Option<usize>,
    /// Window WIDTH/LEVEL in physical units (e.g. 400/40), or a CT window
    /// name: brain, subdural, stroke, lung, mediastinum, soft tissue, liver, bone.
    #[arg(long, allow_hyphen_values = true)]
    window: Option<String>,
    /// A preset: its window if it has one, else its transfer function's colours.
    #[arg(long, conflicts_with = "window")]
    preset: Option<String>,
    /// Slab thickness in mm (a thick slice combined by --slab).
    #[arg(long, allow_negative_numbers = true)]
    slab_mm: Option<f64>,
    /// How a slab combines: mip, minip or mean.
    #[arg(long, default_value = "mip", requires = "slab_mm")]
    slab: SlabMode,
    #[command(flatten)]
    clipping: ClipArgs,
    /// Image size, WIDTHxHEIGHT; the volume is fitted with square pixels.
    #[arg(long, default_value = "512x512", value_parser = parse_image_size)]
    size: (u32, u32),
    /// Leave out the orientation letters and the scale bar.
    #[arg(long)]
    no_annotations: bool,
    #[command(flatten)]
    out: super::output::ImageOutput,
}

/// The patient point the plane passes through, in a volume of `d` voxels
/// placed by `w`.
fn through_point(args: &SliceArgs, d: [usize; 3], w: DAffine3) -> Result<DVec3> {
    let mid = DVec3::new(d[0] as f64 - 1.0, d[1] as f64 - 1.0, d[2] as f64 - 1.0) / 2.0;
    let centre = w.transform_point3(mid);
    let normal = args.plane.normal();
    if let Some(k) = args.index {
        let axis = nearest_index_axis(normal, w);
        if k >= d[axis] {
            bail!(
                "--index {k}: the {} plane steps along voxel axis {axis}, whose indices are 0..={}",
                args.plane.name(),
                d[axis] - 1
            );
        }
        let mut idx = mid;
        idx[axis] = k as f64;
        return Ok(w.transform_point3(idx));
    }
    let Some(at) = args.at_mm else { return Ok(centre) };
    if !at.is_finite() {
        bail!("--at-mm {at}: give a finite position in mm");
    }
    let mut p = centre;
    match args.plane {
        Orientation::Axial => p.z = at,
        Orientation::Coronal => p.y = at,
        Orientation::Sagittal => p.x = at,
        Orientation::Oblique { normal } => p = centre + normal * (at - normal.dot(centre)),
    }
    Ok(p)
}

fn parse_window(s: &str) -> Result<WindowLevel> {
    if let Some((_, w)) = CT_WINDOWS.iter().find(|(name, _)| name.eq_ignore_ascii_case(s.trim())) {
        return Ok(*w);
    }
    let parts: Vec<f64> = s.split('/').map(|p| p.trim().parse::<f64>()).collect::<Result<_, _>>().map_err(|_| {
        anyhow::anyhow!("--window {s:?}: give WIDTH/LEVEL (e.g. 400/40) or a CT window name ({})", window_names())
    })?;
    match parts[..] {
        [width, centre] if width > 0.0 && width.is_finite() && centre.is_finite() => Ok(WindowLevel { width, centre }),
        _ => bail!("--window {s:?}: give WIDTH/LEVEL with a positive width (e.g. 400/40)"),
    }
}

fn window_names() -> String {
    CT_WINDOWS.iter().map(|(n, _)| *n).collect::<Vec<_>>().join(", ")
}

fn colouring(args: &SliceArgs, v: &Volume) -> Result<SliceColouring> {
    if let Some(w) = &args.window {
        return Ok(SliceColouring::Window(parse_window(w)?));
    }
    if let Some(name) = &args.preset {
        let p = super::presets::resolve(name)?;
        eprintln!("preset: {} ({})", p.name, p.modality.name());
        return Ok(match p.window {
            Some(w) => SliceColouring::Window(w),
            None => SliceColouring::transfer(&p.transfer_function(), v.value_range()),
        });
    }
    Ok(SliceColouring::Window(penumbra::mpr::default_window(v)))
}

/// A volume loaded whole, with its own dims and geometry.
fn whole(volume: Volume) -> (Volume, [usize; 3], DAffine3) {
    let (dims, world) = (volume.dims(), volume.world_from_index());
    (volume, dims, world)
}

/// The input as an OME-Zarr store (a folder or a URL) when it is one and
/// no crop box (in the whole volume's indices) is asked for.
fn store_input(args: &SliceArgs) -> Option<Location> {
    match args.input.paths.as_slice() {
        [one] if args.clipping.crop.is_none() => penumbra::io::store_location(one),
        _ => None,
    }
}

/// The voxels of a store's level (the finest unless --level says) that the
/// plane samples, read alone, with the level's dims and geometry: a slice
/// of a store larger than memory reads the chunks it crosses.
fn plane_of_store(args: &SliceArgs, location: &Location) -> Result<(Volume, [usize; 3], DAffine3)> {
    let options = args.input.options();
    let store = Store::open(location, &options)?;
    let levels = store.levels();
    let level = options.part.level.unwrap_or(0);
    let Some(dims) = levels.get(level).map(|l| l.dims) else {
        bail!("--level {level}: the store has {} levels (0–{})", levels.len(), levels.len() - 1);
    };
    let world = store.world_from_index(level);
    let through = through_point(args, dims, world)?;
    let half = args.slab_mm.unwrap_or(0.0) / 2.0;
    // A plane that misses the volume reads one voxel and draws nothing.
    let region = plane_region(dims, world, through, args.plane.normal(), half).unwrap_or([0..1, 0..1, 0..1]);
    let result = store.read(level, Some(region.clone()), &options);
    super::progress::finish();
    let volume = result?;
    let [x, y, z] = region.map(|r| format!("{}..{}", r.start, r.end));
    eprintln!(
        "read voxels x {x}, y {y}, z {z} of level {level} ({}×{}×{}): the plane's chunks",
        dims[0], dims[1], dims[2]
    );
    Ok((volume, dims, world))
}

pub fn run(args: SliceArgs) -> Result<()> {
    args.out.check_free()?;
    if let Some(t) = args.slab_mm
        && !(t.is_finite() && t >= 0.0)
    {
        bail!("--slab-mm {t}: give a thickness of 0 mm or more");
    }
    let (volume, dims, world) = match args.phantom {
        Some(kind) => whole(kind.generate(args.phantom_size.unwrap_or(kind.default_dims()))),
        None if args.input.paths.is_empty() => bail!("give a volume to slice, or --phantom KIND"),
        None => match store_input(&args) {
            Some(location) => plane_of_store(&args, &location)?,
            None => whole(args.input.load()?),
        },
    };
    for w in volume.warnings() {
        eprintln!("warning: {w}");
    }
    let colouring = colouring(&args, &volume)?;
    let through = through_point(&args, dims, world)?;
    let geometry = SliceGeometry::fit(args.plane, through, dims, world, args.size);
    let request = ResliceRequest {
        geometry,
        slab: args.slab_mm.map(|thickness_mm| Slab { thickness_mm, mode: args.slab }),
        clipping: args.clipping.apply(Default::default(), volume.dims())?,
    };
    let values = super::render::gpu_or_cpu(
        args.out.backend,
        args.out.gpu_memory,
        &volume,
        None,
        |renderer| renderer.reslice(&request),
        || reslice(&volume, &request),
    );
    if values.coverage.iter().all(|c| *c == penumbra::mpr::Coverage::Outside) {
        eprintln!("warning: the plane misses the volume: the image is empty");
    }
    let normal = geometry.normal();
    let l = geometry.letters();
    eprintln!(
        "{} through ({:.1}, {:.1}, {:.1}) mm, normal ({:.3}, {:.3}, {:.3}); {:.3} mm per pixel; slice step {:.3} mm; left {} right {} top {} bottom {}",
        args.plane.name(),
        through.x,
        through.y,
        through.z,
        normal.x,
        normal.y,
        normal.z,
        geometry.pixel_mm,
        slice_step_mm(normal, world),
        l.left,
        l.right,
        l.top,
        l.bottom
    );
    let mut image = colourize(&values, &colouring);
    if !args.no_annotations {
        annotate(&mut image, &geometry);
    }
    args.out.write(&image)
}
