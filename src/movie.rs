//! Movies: frames that turn the camera or the light once round, or step
//! through a 4D volume's time points, written as a looping GIF or animated
//! PNG (by the file's extension) through a temporary file. `penumbra movie`
//! and the viewer's Screenshots panel both make them here.

use crate::frame::FrameParams;
use crate::geometry::{Light, LightFrame};
use std::f64::consts::TAU;
use std::path::Path;

/// What the file's extension asks for.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Container {
    Gif,
    Apng,
}

impl Container {
    /// From the file's extension: `.gif`, `.png` or `.apng`; anything else
    /// is refused with the formats there are.
    pub fn of(path: &Path) -> Result<Container, String> {
        let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
        match ext.as_deref() {
            Some("gif") => Ok(Container::Gif),
            Some("png" | "apng") => Ok(Container::Apng),
            other => Err(format!(
                "{}: movies are written as .gif or .png (animated PNG){}",
                path.display(),
                if other == Some("mp4") { "; .mp4 needs a video encoder this build does not have" } else { "" }
            )),
        }
    }
}

/// What changes from frame to frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Motion {
    Turntable(u32),
    LightSweep(u32),
    /// Every time point of a 4D input.
    Time,
}

impl Motion {
    pub fn name(self) -> &'static str {
        match self {
            Motion::Turntable(_) => "turntable",
            Motion::LightSweep(_) => "light sweep",
            Motion::Time => "time points",
        }
    }

    /// How many frames, with `volumes` volumes to draw.
    pub fn frame_count(self, volumes: usize) -> u32 {
        match self {
            Motion::Turntable(n) | Motion::LightSweep(n) => n,
            Motion::Time => volumes as u32,
        }
    }

    /// Frame `i` of `n`: which volume it draws, with the camera
    /// (turntable) or the light (sweep) turned by i/n of a turn.
    pub fn frame(self, base: &FrameParams, i: u32, n: u32) -> (usize, FrameParams) {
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

/// The light turned by `turn` on screen; one fixed to the patient turns
/// as it would in the anterior view it was set in.
pub fn swept(light: Light, turn: f64) -> Light {
    let rotation_rad = light.rotation_rad + turn;
    let frame = match light.frame {
        LightFrame::Camera => LightFrame::Camera,
        LightFrame::Patient { .. } => LightFrame::Patient {
            direction_in_world: Light::patient_direction_from_anterior(light.tilt_rad, rotation_rad),
        },
    };
    Light { rotation_rad, frame, ..light }
}

/// Writes `images` as a movie at `path` (its container by extension),
/// `fps` frames a second, through a temporary file; an existing file is
/// kept unless `overwrite`.
pub fn write(path: &Path, overwrite: bool, images: Vec<image::RgbaImage>, fps: f64) -> Result<(), String> {
    let container = Container::of(path)?;
    if images.is_empty() {
        return Err(format!("{}: a movie needs at least one frame", path.display()));
    }
    crate::io::write_atomically(path, overwrite, |w| match container {
        Container::Gif => write_gif(w, images, fps),
        Container::Apng => write_apng(w, &images, fps),
    })
    .map_err(|e| e.to_string())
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
        assert_eq!(Container::of(Path::new("a.GIF")).unwrap(), Container::Gif);
        assert_eq!(Container::of(Path::new("a.png")).unwrap(), Container::Apng);
        let e = Container::of(Path::new("a.mp4")).unwrap_err();
        assert!(e.contains(".gif or .png") && e.contains(".mp4"), "{e}");
        assert!(Container::of(Path::new("a")).is_err());
    }
}
