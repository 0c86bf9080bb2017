//! `penumbra validate`: MDOS's shadows against the oracle of its optical
//! model, per light (aperture, tilt, rotation), on the shadow scene.

use anyhow::{Context, Result};
use clap::Args;
use penumbra::validate::{self, Case, Height, Setup};

#[derive(Args)]
pub struct ValidateArgs {
    /// Print a JSON array instead of a table.
    #[arg(long)]
    json: bool,
    /// Voxels per axis of the shadow scene.
    #[arg(long, default_value_t = 64)]
    voxels: usize,
    /// Image width and height, pixels.
    #[arg(long, default_value_t = 160)]
    pixels: u32,
    /// Slice spacing as a share of the voxel spacing.
    #[arg(long, default_value_t = 0.5)]
    spacing: f64,
    /// The oracle's eye-ray step, in voxels (finer: slower, closer to the model).
    #[arg(long, default_value_t = penumbra::oracle::Quality::default().ray_step)]
    oracle_step: f64,
    /// Only this light: aperture,tilt,rotation in degrees (repeatable).
    #[arg(long, value_parser = parse_case)]
    case: Vec<Case>,
    /// Write each case's images (MDOS, oracle, with and without the
    /// sphere) as PNG into this folder.
    #[arg(long, value_name = "DIR")]
    images: Option<std::path::PathBuf>,
}

fn parse_case(s: &str) -> Result<Case, String> {
    let v: Vec<f64> =
        s.split(',').map(|p| p.trim().parse::<f64>().map_err(|e| format!("{p:?}: {e}"))).collect::<Result<_, _>>()?;
    match v[..] {
        [aperture_deg, tilt_deg, rotation_deg] => Ok(Case { aperture_deg, tilt_deg, rotation_deg }),
        _ => Err(format!("{s:?}: expected aperture,tilt,rotation in degrees")),
    }
}

pub fn run(args: ValidateArgs) -> Result<()> {
    if !(8..=512).contains(&args.voxels)
        || !(16..=2048).contains(&args.pixels)
        || args.spacing.is_nan()
        || args.spacing <= 0.0
    {
        anyhow::bail!("validate: --voxels must be 8–512, --pixels 16–2048 and --spacing positive");
    }
    if args.oracle_step.is_nan() || args.oracle_step <= 0.0 || args.oracle_step > 1.0 {
        anyhow::bail!("validate: --oracle-step must be in (0, 1] voxels");
    }
    let quality = penumbra::oracle::Quality { ray_step: args.oracle_step, ..Default::default() };
    let setup = |height| Setup {
        height,
        voxels: args.voxels,
        pixels: args.pixels,
        spacing_of_voxel: args.spacing,
        quality,
        camera: penumbra::validate::top_camera(),
    };
    // Each case renders on all cores already; one at a time keeps memory low.
    let cases = if args.case.is_empty() { validate::sweep() } else { args.case.clone() };
    if let Some(dir) = &args.images {
        std::fs::create_dir_all(dir).with_context(|| format!("{}: cannot create the folder", dir.display()))?;
    }
    let mut results = Vec::new();
    for (height, case) in Height::ALL.iter().flat_map(|h| cases.iter().map(move |c| (*h, c))) {
        let setup = setup(height);
        let images = validate::images(&setup, case);
        if let Some(dir) = &args.images {
            let stem = format!("{}-a{}-t{}-r{}", height.name(), case.aperture_deg, case.tilt_deg, case.rotation_deg);
            for (name, img) in [
                ("mdos", &images.mdos),
                ("mdos-plain", &images.mdos_plain),
                ("oracle", &images.oracle),
                ("oracle-plain", &images.oracle_plain),
            ] {
                let path = dir.join(format!("{stem}-{name}.png"));
                img.save(&path).with_context(|| format!("{}: cannot write", path.display()))?;
            }
        }
        results.push(validate::compare(&setup, case, &images));
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&results)?);
        return Ok(());
    }
    let f = |v: Option<f64>| v.map_or("—".to_string(), |v| format!("{v:.2}"));
    println!(
        "| phantom | aperture ° | tilt ° | rotation ° | mean |Δ| levels | p99 |Δ| levels | darkening mean |Δ| % | offset error px | edge width error px (MDOS / oracle) |"
    );
    println!("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |");
    for r in &results {
        println!(
            "| {} | {} | {} | {} | {:.2} | {:.1} | {:.1} | {} | {} ({} / {}) |",
            r.phantom,
            r.aperture_deg,
            r.tilt_deg,
            r.rotation_deg,
            r.mean_abs_levels,
            r.p99_abs_levels,
            r.mean_darkening_error_pct,
            f(r.offset_error_px),
            f(r.edge_width_error_px),
            f(r.edge_width_px),
            f(r.reference_edge_width_px)
        );
    }
    Ok(())
}
