//! `penumbra info`: what a volume is, as text or one JSON object.

use super::input::InputArgs;
use anyhow::Result;
use clap::Args;
use penumbra::io::human_bytes;
use penumbra::volume::Volume;
use serde_json::json;

#[derive(Args)]
pub struct InfoArgs {
    #[command(flatten)]
    input: InputArgs,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
}

pub fn run(args: InfoArgs) -> Result<()> {
    let volume = args.input.load()?;
    let name = args.input.paths.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(" ");
    if args.json {
        println!("{}", serde_json::to_string_pretty(&to_json(&name, &volume))?);
    } else {
        print!("{}", to_text(&name, &volume));
    }
    Ok(())
}

/// The direction matrix row-major: `direction[r][c]` is component r of axis c.
fn direction_rows(v: &Volume) -> [[f64; 3]; 3] {
    let d = v.direction();
    let cols = [d.x_axis, d.y_axis, d.z_axis];
    std::array::from_fn(|r| std::array::from_fn(|c| cols[c][r]))
}

fn unit_suffix(v: &Volume) -> String {
    match v.unit().symbol() {
        "" => String::new(),
        s => format!(" {s}"),
    }
}

pub fn to_json(name: &str, v: &Volume) -> serde_json::Value {
    let range = v.value_range();
    let stored = v.stored_range();
    let r = v.rescale();
    let (levels, loaded) = v.levels();
    json!({
        "path": name,
        "dims": v.dims(),
        "spacing_mm": v.spacing_mm().to_array(),
        "origin_mm": v.origin_mm().to_array(),
        // The middle of the voxel grid in patient space (a natural point for --clip).
        "centre_mm": v.world_from_index().transform_point3((glam::DVec3::from(v.dims().map(|d| d as f64)) - 1.0) / 2.0).to_array(),
        "direction": direction_rows(v),
        "voxel_type": v.voxel_type().name(),
        "value_range": [range.min, range.max],
        "stored_range": [stored.min, stored.max],
        "rescale": { "slope": r.slope, "intercept": r.intercept },
        "unit": v.unit().symbol(),
        "modality": v.modality().name(),
        "series_uid": v.series_uid(),
        "slice_count": v.dims()[2],
        // A 4D file's time points (1 for a 3D volume), which one this is,
        // and each one's time in seconds from the first (null where the
        // file gives none).
        "time_points": v.time().count,
        "time_point": v.time().index,
        "time_s": v.time().times_s,
        // A multiscale source's resolution levels, finest first (the volume
        // itself for a single-resolution file), and the one loaded.
        "levels": levels.iter().map(|l| json!({"dims": l.dims, "spacing_mm": l.spacing_mm})).collect::<Vec<_>>(),
        "level": loaded,
        "memory_bytes": v.voxels().as_bytes().len(),
        "warnings": v.warnings().iter().map(ToString::to_string).collect::<Vec<_>>(),
    })
}

fn fmt_vec(v: [f64; 3], precision: usize) -> String {
    v.map(|x| format!("{x:.precision$}")).join(" × ")
}

pub fn to_text(name: &str, v: &Volume) -> String {
    let d = v.dims();
    let range = v.value_range();
    let o = v.origin_mm();
    let rows = direction_rows(v);
    let r = v.rescale();
    let unit = unit_suffix(v);
    let mut out = String::new();
    let mut line = |label: &str, value: String| out.push_str(&format!("  {label:<12} {value}\n"));
    line("dims", format!("{} × {} × {} voxels", d[0], d[1], d[2]));
    line("spacing", format!("{} mm", fmt_vec(v.spacing_mm().to_array(), 4)));
    line("extent", format!("{} mm", fmt_vec(v.extent_mm().to_array(), 1)));
    line("origin", format!("({:.3}, {:.3}, {:.3}) mm (LPS)", o.x, o.y, o.z));
    let row = |r: [f64; 3]| r.map(|x| format!("{x:>7.4}")).join(" ");
    line("direction", format!("[{}]", row(rows[0])));
    line("", format!("[{}]", row(rows[1])));
    line("", format!("[{}]", row(rows[2])));
    line("voxel type", format!("{} ({})", v.voxel_type(), human_bytes(v.voxels().as_bytes().len() as u64)));
    if !r.is_identity() {
        line("rescale", format!("stored × {} + {}", r.slope, r.intercept));
    }
    line("value range", format!("{} … {}{unit}", range.min, range.max));
    line("modality", v.modality().name().to_string());
    if let Some(uid) = v.series_uid() {
        line("series UID", uid.to_string());
    }
    line("slices", d[2].to_string());
    let (levels, loaded) = v.levels();
    if levels.len() > 1 {
        for (i, l) in levels.iter().enumerate() {
            let [x, y, z] = l.dims;
            let this = if i == loaded { " (loaded)" } else { "" };
            let text = format!("{i}: {x} × {y} × {z} at {} mm{this}", fmt_vec(l.spacing_mm, 4));
            line(if i == 0 { "levels" } else { "" }, text);
        }
    }
    let t = v.time();
    if t.count > 1 {
        let step = t
            .times_s
            .as_ref()
            .and_then(|s| s.get(1))
            .map_or(String::new(), |s| format!(", {} s apart", (s * 1e4).round() / 1e4));
        line("time points", format!("{} (this is {}){step}", t.count, t.index));
    }
    if v.warnings().is_empty() {
        line("warnings", "none".to_string());
    } else {
        for (i, w) in v.warnings().iter().enumerate() {
            line(if i == 0 { "warnings" } else { "" }, format!("- {w}"));
        }
    }
    format!("{name}\n{out}")
}
