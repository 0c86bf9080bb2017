//! `penumbra movie`: a turntable or a light sweep as an animated GIF or
//! PNG, every frame drawn as `render` draws one, at exactly the size asked.

use super::render::{RenderArgs, gpu_or_cpu};
use anyhow::{Result, bail};
use clap::Args;
use penumbra::frame::{FrameParams, FramePlan};
use penumbra::movie::{Container, Motion};

#[derive(Args)]
#[command(group(clap::ArgGroup::new("motion").required(true)))]
pub struct MovieArgs {
    #[command(flatten)]
    render: RenderArgs,
    /// N frames, one turn of the camera about the patient's vertical axis.
    #[arg(long, value_name = "N", group = "motion", value_parser = clap::value_parser!(u32).range(2..=3600))]
    turntable: Option<u32>,
    /// N frames, the light once round the view at its tilt.
    #[arg(long, value_name = "N", group = "motion", value_parser = clap::value_parser!(u32).range(2..=3600))]
    light_sweep: Option<u32>,
    /// A frame per time point of a 4D input, in the file's order.
    #[arg(long, group = "motion", conflicts_with = "time_point")]
    time: bool,
    /// With --time: only time points A to B (0-based, both included).
    #[arg(long, value_name = "A..B", requires = "time", value_parser = super::input::parse_time_range)]
    time_range: Option<std::ops::RangeInclusive<usize>>,
    /// Frames per second, 0.1–100.
    #[arg(long, default_value_t = 10.0, value_parser = fps)]
    fps: f64,
}

fn fps(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if (0.1..=100.0).contains(&v) => Ok(v),
        _ => Err(format!("'{s}': give frames per second in 0.1–100")),
    }
}

/// The motion asked for and the volumes it draws: the one given, or every
/// time point of a 4D input (all within the memory ceiling together).
fn motion(args: &MovieArgs, first: penumbra::volume::Volume) -> Result<(Motion, Vec<penumbra::volume::Volume>)> {
    let motion = match (args.turntable, args.light_sweep, args.time) {
        (Some(n), _, _) => Motion::Turntable(n),
        (None, Some(n), _) => Motion::LightSweep(n),
        (None, None, true) => Motion::Time,
        (None, None, false) => unreachable!("clap requires a motion"),
    };
    if !matches!(motion, Motion::Time) {
        return Ok((motion, vec![first]));
    }
    if first.time().count < 2 {
        bail!("--time needs a 4D input: this one holds a single time point");
    }
    let volumes = super::input::load_time_points(args.render.input(), first, args.time_range.as_ref(), false)?;
    Ok((Motion::Time, volumes))
}

pub fn run(args: MovieArgs) -> Result<()> {
    let out = args.render.output();
    Container::of(&out.output).map_err(anyhow::Error::msg)?;
    out.check_free()?;
    let (volume, params, tf) = args.render.scene()?;
    let (motion, volumes) = motion(&args, volume)?;
    let n = motion.frame_count(volumes.len());
    let frames: Vec<(usize, FrameParams)> = (0..n).map(|i| motion.frame(&params, i, n)).collect();
    for w in &FramePlan::for_volume(&volumes[0], &params).warnings {
        eprintln!("warning: {w}");
    }
    let bar = super::progress::counter(n as u64, "frames");
    let start = std::time::Instant::now();
    let images = gpu_or_cpu(
        out.backend,
        out.gpu_memory,
        &volumes[0],
        Some(&tf),
        |renderer| {
            renderer.set_transfer_function(&tf, volumes[0].value_range());
            let mut uploaded = 0;
            frames
                .iter()
                .map(|&(v, p)| {
                    if v != uploaded {
                        renderer.set_volume(&volumes[v])?;
                        renderer.set_transfer_function(&tf, volumes[v].value_range());
                        uploaded = v;
                    }
                    let image =
                        renderer.stream_bricks(&volumes[v], &p).and_then(|_| renderer.render(&p)).map(|f| f.image);
                    bar.inc(1);
                    image
                })
                .collect::<Result<Vec<_>, _>>()
        },
        || {
            bar.reset();
            let prepared: Vec<_> = volumes.iter().map(penumbra::reference::Prepared::of).collect();
            frames
                .iter()
                .map(|&(v, p)| {
                    let plan = FramePlan::for_volume(&volumes[v], &p);
                    let image = penumbra::reference::render_prepared(&volumes[v], &prepared[v], &tf, &plan);
                    bar.inc(1);
                    image
                })
                .collect()
        },
    );
    bar.finish_and_clear();
    eprintln!(
        "{} frames of {}×{} ({}), {:.1} s",
        n,
        params.width,
        params.height,
        motion.name(),
        start.elapsed().as_secs_f64()
    );
    penumbra::movie::write(&out.output, out.force, images, args.fps).map_err(anyhow::Error::msg)?;
    eprintln!("wrote {}", out.output.display());
    Ok(())
}
