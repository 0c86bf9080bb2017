//! `penumbra movie`: a turntable or a light sweep as an animated GIF or
//! PNG, every frame drawn as `render` draws one, at exactly the size asked.

use super::render::{RenderArgs, gpu_or_cpu};
use anyhow::{Context, Result, bail};
use clap::Args;
use penumbra::frame::{FrameParams, FramePlan};
use penumbra::geometry::{Light, LightFrame};
use std::f64::consts::TAU;
use std::path::Path;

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

/// What the file's extension asks for.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Container {
    Gif,
    Apng,
}

fn container(path: &Path) -> Result<Container> {
    let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
    match ext.as_deref() {
        Some("gif") => Ok(Container::Gif),
        Some("png" | "apng") => Ok(Container::Apng),
        other => bail!(
            "{}: movies are written as .gif or .png (animated PNG){}",
            path.display(),
            if other == Some("mp4") { "; .mp4 needs a video encoder this build does not have" } else { "" }
        ),
    }
}

/// What changes from frame to frame.
#[derive(Clone, Copy)]
enum Motion {
    Turntable(u32),
    LightSweep(u32),
    /// Every time point of a 4D input.
    Time,
}

impl Motion {
    fn name(self) -> &'static str {
        match self {
            Motion::Turntable(_) => "turntable",
            Motion::LightSweep(_) => "light sweep",
            Motion::Time => "time points",
        }
    }

    /// How many frames, with `volumes` volumes to draw.
    fn frame_count(self, volumes: usize) -> u32 {
        match self {
            Motion::Turntable(n) | Motion::LightSweep(n) => n,
            Motion::Time => volumes as u32,
        }
    }

    /// Frame `i` of `n`: which volume it draws, with the camera
    /// (turntable) or the light (sweep) turned by i/n of a turn.
    fn frame(self, base: &FrameParams, i: u32, n: u32) -> (usize, FrameParams) {
        let turn = TAU * i as f64 / n as f64;
        let mut p = *base;
        match self {
            Motion::Turntable(_) => p.camera.azimuth_rad += turn,
            Motion::LightSweep(_) => p.light = swept(base.light, turn),
            Motion::Time => return (i as usize, p),
        }
        (0, p)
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
    let range = super::input::time_points(args.render.input(), &first, args.time_range.as_ref())?;
    let mut volumes = Vec::new();
    for t in range {
        volumes.push(if t == first.time().index { first.clone() } else { args.render.volume_at(t)? });
    }
    Ok((Motion::Time, volumes))
}

/// The light turned by `turn` on screen; one fixed to the patient turns
/// as it would in the anterior view it was set in.
fn swept(light: Light, turn: f64) -> Light {
    let rotation_rad = light.rotation_rad + turn;
    let frame = match light.frame {
        LightFrame::Camera => LightFrame::Camera,
        LightFrame::Patient { .. } => LightFrame::Patient {
            direction_in_world: Light::patient_direction_from_anterior(light.tilt_rad, rotation_rad),
        },
    };
    Light { rotation_rad, frame, ..light }
}

pub fn run(args: MovieArgs) -> Result<()> {
    let out = args.render.output();
    let kind = container(&out.output)?;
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
        &volumes[0],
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
                    let image = renderer.render(&p).map(|f| f.image);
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
    penumbra::io::write_atomically(&out.output, out.force, |w| match kind {
        Container::Gif => write_gif(w, images, args.fps),
        Container::Apng => write_apng(w, &images, args.fps),
    })
    .with_context(|| format!("writing {}", out.output.display()))?;
    eprintln!("wrote {}", out.output.display());
    Ok(())
}

/// A looping GIF (each frame quantised to its own 256 colours; delays in
/// whole hundredths of a second, as GIF counts them).
fn write_gif(w: &mut impl std::io::Write, images: Vec<image::RgbaImage>, fps: f64) -> std::io::Result<()> {
    use image::codecs::gif::{GifEncoder, Repeat};
    let mut encoder = GifEncoder::new_with_speed(w, 10);
    encoder.set_repeat(Repeat::Infinite).map_err(std::io::Error::other)?;
    let delay = image::Delay::from_numer_denom_ms((1000.0 / fps).round().max(1.0) as u32, 1);
    for image in images {
        encoder.encode_frame(image::Frame::from_parts(image, 0, 0, delay)).map_err(std::io::Error::other)?;
    }
    Ok(())
}

/// A looping animated PNG: lossless, straight alpha.
fn write_apng(w: &mut impl std::io::Write, images: &[image::RgbaImage], fps: f64) -> std::io::Result<()> {
    let (width, height) = images[0].dimensions();
    let mut encoder = png::Encoder::new(w, width, height);
    encoder.set_color(png::ColorType::Rgba);
    encoder.set_depth(png::BitDepth::Eight);
    encoder.set_animated(images.len() as u32, 0).map_err(std::io::Error::other)?;
    // The delay as a fraction of a second: 1000 / fps ms.
    encoder.set_frame_delay((1000.0 / fps).round().clamp(1.0, 10_000.0) as u16, 1000).map_err(std::io::Error::other)?;
    let mut writer = encoder.write_header().map_err(std::io::Error::other)?;
    for image in images {
        writer.write_image_data(image.as_raw()).map_err(std::io::Error::other)?;
    }
    writer.finish().map_err(std::io::Error::other)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_turn_the_camera_or_the_light_once_round() {
        let base = FrameParams::default();
        let (_, quarter) = Motion::Turntable(4).frame(&base, 1, 4);
        assert!((quarter.camera.azimuth_rad - base.camera.azimuth_rad - TAU / 4.0).abs() < 1e-12);
        assert_eq!(quarter.light, base.light);
        let (_, half) = Motion::LightSweep(4).frame(&base, 2, 4);
        assert!((half.light.rotation_rad - base.light.rotation_rad - TAU / 2.0).abs() < 1e-12);
        assert_eq!(half.camera, base.camera);
        // A patient-fixed light turns as the anterior view would show it.
        let fixed = Light { frame: LightFrame::Patient { direction_in_world: glam::DVec3::X }, ..Light::default() };
        let turned = swept(fixed, TAU / 4.0);
        let expected = Light::patient_direction_from_anterior(fixed.tilt_rad, fixed.rotation_rad + TAU / 4.0);
        assert_eq!(turned.frame, LightFrame::Patient { direction_in_world: expected });
    }

    #[test]
    fn the_extension_chooses_the_container_and_mp4_is_refused_by_name() {
        assert_eq!(container(Path::new("a.GIF")).unwrap(), Container::Gif);
        assert_eq!(container(Path::new("a.png")).unwrap(), Container::Apng);
        let e = container(Path::new("a.mp4")).unwrap_err().to_string();
        assert!(e.contains(".gif or .png") && e.contains(".mp4"), "{e}");
        assert!(container(Path::new("a")).is_err());
    }
}
