//! Burnt-in annotations for exported slices: orientation letters on the
//! edges and a scale bar, drawn with a small built-in bitmap font (the
//! viewer draws its own with egui).

use super::SliceGeometry;
use image::{Rgba, RgbaImage};

/// 5×7 glyphs, one row per byte, bit 4 the leftmost column.
fn glyph(c: char) -> Option<[u8; 7]> {
    Some(match c {
        'A' => [0x0E, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11],
        'P' => [0x1E, 0x11, 0x11, 0x1E, 0x10, 0x10, 0x10],
        'L' => [0x10, 0x10, 0x10, 0x10, 0x10, 0x10, 0x1F],
        'R' => [0x1E, 0x11, 0x11, 0x1E, 0x14, 0x12, 0x11],
        'S' => [0x0F, 0x10, 0x10, 0x0E, 0x01, 0x01, 0x1E],
        'I' => [0x0E, 0x04, 0x04, 0x04, 0x04, 0x04, 0x0E],
        'm' => [0x00, 0x00, 0x1A, 0x15, 0x15, 0x15, 0x15],
        '.' => [0x00, 0x00, 0x00, 0x00, 0x00, 0x0C, 0x0C],
        ' ' => [0; 7],
        '0' => [0x0E, 0x11, 0x13, 0x15, 0x19, 0x11, 0x0E],
        '1' => [0x04, 0x0C, 0x04, 0x04, 0x04, 0x04, 0x0E],
        '2' => [0x0E, 0x11, 0x01, 0x02, 0x04, 0x08, 0x1F],
        '3' => [0x1F, 0x02, 0x04, 0x02, 0x01, 0x11, 0x0E],
        '4' => [0x02, 0x06, 0x0A, 0x12, 0x1F, 0x02, 0x02],
        '5' => [0x1F, 0x10, 0x1E, 0x01, 0x01, 0x11, 0x0E],
        '6' => [0x06, 0x08, 0x10, 0x1E, 0x11, 0x11, 0x0E],
        '7' => [0x1F, 0x01, 0x02, 0x04, 0x08, 0x08, 0x08],
        '8' => [0x0E, 0x11, 0x11, 0x0E, 0x11, 0x11, 0x0E],
        '9' => [0x0E, 0x11, 0x11, 0x0F, 0x01, 0x02, 0x0C],
        _ => return None,
    })
}

const TEXT: Rgba<u8> = Rgba([255, 220, 80, 255]);
const SHADOW: Rgba<u8> = Rgba([0, 0, 0, 255]);

/// Glyph pixels are `scale`×`scale` blocks; glyphs 6 columns apart.
fn text_size(text: &str, scale: u32) -> (u32, u32) {
    ((text.chars().count() as u32 * 6).saturating_sub(1) * scale, 7 * scale)
}

fn put(img: &mut RgbaImage, x: i64, y: i64, colour: Rgba<u8>) {
    if x >= 0 && y >= 0 && (x as u32) < img.width() && (y as u32) < img.height() {
        img.put_pixel(x as u32, y as u32, colour);
    }
}

fn draw_text(img: &mut RgbaImage, text: &str, x0: i64, y0: i64, scale: u32) {
    let s = scale as i64;
    // A one-pixel black shadow keeps the text legible on bright tissue.
    for (colour, offset) in [(SHADOW, 1), (TEXT, 0)] {
        for (n, c) in text.chars().enumerate() {
            let Some(rows) = glyph(c) else { continue };
            for (r, bits) in rows.iter().enumerate() {
                for col in 0..5 {
                    if bits & (0x10 >> col) != 0 {
                        for dy in 0..s {
                            for dx in 0..s {
                                let x = x0 + (n as i64 * 6 + col) * s + dx + offset;
                                let y = y0 + r as i64 * s + dy + offset;
                                put(img, x, y, colour);
                            }
                        }
                    }
                }
            }
        }
    }
}

/// The longest of 1, 2, 5 × 10ⁿ mm that fits in `max_mm`.
pub fn scale_bar_mm(max_mm: f64) -> f64 {
    let mut best = 0.0;
    let mut decade = 1e-3;
    while decade <= max_mm {
        for m in [1.0, 2.0, 5.0] {
            if m * decade <= max_mm {
                best = m * decade;
            }
        }
        decade *= 10.0;
    }
    best
}

fn format_mm(mm: f64) -> String {
    if mm >= 1.0 { format!("{mm:.0} mm") } else { format!("{mm} mm") }
}

/// Draws the orientation letters at the middle of each edge and a scale bar
/// (at most a quarter of the width) in the bottom right corner.
pub fn annotate(img: &mut RgbaImage, g: &SliceGeometry) {
    let (w, h) = (img.width() as i64, img.height() as i64);
    let scale = if w.min(h) >= 320 { 2 } else { 1 };
    let margin = 4 * scale as i64;
    let letters = g.letters();
    let size = |t: &str| {
        let (tw, th) = text_size(t, scale);
        (tw as i64, th as i64)
    };
    let (_, lh) = size(&letters.left);
    draw_text(img, &letters.left, margin, (h - lh) / 2, scale);
    let (rw, rh) = size(&letters.right);
    draw_text(img, &letters.right, w - margin - rw, (h - rh) / 2, scale);
    let (tw, _) = size(&letters.top);
    draw_text(img, &letters.top, (w - tw) / 2, margin, scale);
    let (bw, bh) = size(&letters.bottom);
    draw_text(img, &letters.bottom, (w - bw) / 2, h - margin - bh, scale);

    let bar_mm = scale_bar_mm(w as f64 / 4.0 * g.pixel_mm);
    if bar_mm <= 0.0 {
        return;
    }
    let bar_px = (bar_mm / g.pixel_mm).round() as i64;
    let label = format_mm(bar_mm);
    let (label_w, label_h) = size(&label);
    let x1 = w - margin;
    let y = h - margin - label_h - 3 * scale as i64;
    for (colour, offset) in [(SHADOW, 1), (TEXT, 0)] {
        for x in x1 - bar_px..x1 {
            for t in 0..scale as i64 {
                put(img, x + offset, y + t + offset, colour);
            }
        }
        for tick in [x1 - bar_px, x1 - 1] {
            for dy in -2 * scale as i64..=0 {
                put(img, tick + offset, y + dy + offset, colour);
            }
        }
    }
    draw_text(img, &label, x1 - label_w, h - margin - label_h, scale);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_scale_bar_is_a_round_length() {
        assert_eq!(scale_bar_mm(73.0), 50.0);
        assert_eq!(scale_bar_mm(19.9), 10.0);
        assert_eq!(scale_bar_mm(2.0), 2.0);
        assert_eq!(format_mm(50.0), "50 mm");
    }

    #[test]
    fn every_orientation_letter_and_digit_has_a_glyph() {
        for c in "APLRSI0123456789m. ".chars() {
            assert!(glyph(c).is_some(), "{c}");
        }
    }
}
