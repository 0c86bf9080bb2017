//! From a slice's physical values to pixels: window/level grey or the
//! transfer function's colours; clipped-away parts dimmed, outside black.

use super::{Coverage, SliceValues};
use crate::transfer::{LUT_SIZE, TransferFunction, WindowLevel};
use crate::volume::ValueRange;

/// Brightness kept where a clip plane or the crop box cuts the volume away.
pub const CLIPPED_DIMMING: f32 = 0.3;

#[derive(Clone, Debug, PartialEq)]
pub enum SliceColouring {
    Window(WindowLevel),
    /// The transfer function's colour (its opacity ignored: a slice shows
    /// every value), as baked over `range`.
    Transfer {
        lut: Vec<[f32; 4]>,
        range: ValueRange,
    },
}

impl SliceColouring {
    pub fn transfer(tf: &TransferFunction, range: ValueRange) -> SliceColouring {
        SliceColouring::Transfer { lut: tf.bake(range, LUT_SIZE), range }
    }

    /// Linear RGB in [0, 1] of a physical value.
    pub fn rgb(&self, value: f32) -> [f32; 3] {
        match self {
            SliceColouring::Window(w) => [w.grey(value as f64) as f32; 3],
            SliceColouring::Transfer { lut, range } => {
                let last = (lut.len() - 1) as f32;
                let width = range.width() as f32;
                let u = if width > 0.0 { ((value - range.min as f32) / width * last).clamp(0.0, last) } else { 0.0 };
                let (i0, f) = (u.floor(), u - u.floor());
                let (a, b) = (lut[i0 as usize], lut[(i0 as usize + 1).min(lut.len() - 1)]);
                std::array::from_fn(|c| a[c] * (1.0 - f) + b[c] * f)
            }
        }
    }
}

/// The window a slice view opens with: for CT the soft-tissue window,
/// otherwise the 0.5–99.5 % range of the volume's values.
pub fn default_window(v: &crate::volume::Volume) -> WindowLevel {
    if v.modality() == crate::volume::Modality::Ct {
        return WindowLevel { width: 400.0, centre: 40.0 };
    }
    let h = v.histogram(1024);
    let (lo, hi) = (h.quantile(0.005), h.quantile(0.995));
    if hi > lo {
        WindowLevel { width: hi - lo, centre: (lo + hi) / 2.0 }
    } else {
        WindowLevel { width: 1.0, centre: lo }
    }
}

pub fn colourize(slice: &SliceValues, colouring: &SliceColouring) -> image::RgbaImage {
    let g = &slice.geometry;
    let mut img = image::RgbaImage::from_pixel(g.width, g.height, image::Rgba([0, 0, 0, 255]));
    for (px, (&v, &c)) in img.pixels_mut().zip(slice.values.iter().zip(&slice.coverage)) {
        let dim = match c {
            Coverage::Outside => continue,
            Coverage::Kept => 1.0,
            Coverage::Clipped => CLIPPED_DIMMING,
        };
        let rgb = colouring.rgb(v);
        let q = |x: f32| ((x * dim).clamp(0.0, 1.0) * 255.0).round() as u8;
        *px = image::Rgba([q(rgb[0]), q(rgb[1]), q(rgb[2]), 255]);
    }
    img
}
