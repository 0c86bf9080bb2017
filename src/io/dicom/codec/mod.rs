//! Pixel codecs penumbra runs itself, in pure Rust: JPEG-LS (lossless and
//! near-lossless), JPEG Extended at 12 bits, and RLE Lossless at every bit
//! depth. dicom-pixeldata's adapters cover the rest (native, deflate, JPEG
//! baseline and lossless, JPEG 2000); its JPEG-LS adapter needs CharLS (a C++
//! build through cmake), its JPEG decoder stops at 8 bits and its RLE
//! decoder at 16 (PS3.5 8.2, Annex G).
//!
//! Each decoder returns the frame as dicom-pixeldata does: samples of
//! `bits_allocated` bits in native byte order, so [`super::decode`] treats
//! both alike.

mod jpeg;
mod jpegls;
mod rle;

use super::series::PixelFormat;

pub const JPEG_EXTENDED: &str = "1.2.840.10008.1.2.4.51";
pub const JPEG_LS_LOSSLESS: &str = "1.2.840.10008.1.2.4.80";
pub const JPEG_LS_NEAR_LOSSLESS: &str = "1.2.840.10008.1.2.4.81";
pub const RLE_LOSSLESS: &str = "1.2.840.10008.1.2.5";

/// What one frame decodes into.
#[derive(Debug)]
pub struct DecodedFrame {
    /// `rows × columns × samples` samples of `bits_allocated` bits, native order.
    pub bytes: Vec<u8>,
    /// Colour samples plane after plane (as RLE stores them) rather than
    /// interleaved per pixel.
    pub planar: bool,
}

/// The frame's size and sample layout, from the header.
#[derive(Clone, Copy, Debug)]
pub struct FrameShape {
    pub rows: u32,
    pub columns: u32,
    pub pixel: PixelFormat,
}

impl FrameShape {
    fn pixels(&self) -> usize {
        self.rows as usize * self.columns as usize
    }

    fn samples(&self) -> usize {
        self.pixels() * self.pixel.samples_per_pixel as usize
    }
}

/// The transfer syntaxes this module decodes whatever the frame holds.
pub fn decodes(transfer_syntax: &str) -> bool {
    matches!(transfer_syntax, JPEG_LS_LOSSLESS | JPEG_LS_NEAR_LOSSLESS | RLE_LOSSLESS)
}

/// Whether this module decodes some frames of `transfer_syntax` (which
/// ones, [`decodes_frame`] tells from the frame's bytes).
pub fn may_decode(transfer_syntax: &str) -> bool {
    decodes(transfer_syntax) || transfer_syntax == JPEG_EXTENDED
}

/// Whether this module decodes `frame` of `transfer_syntax`: every JPEG-LS
/// and RLE frame, and JPEG Extended frames above 8 bits (dicom-pixeldata
/// decodes 8-bit ones).
pub fn decodes_frame(transfer_syntax: &str, frame: &[u8]) -> bool {
    decodes(transfer_syntax) || (transfer_syntax == JPEG_EXTENDED && jpeg::precision(frame).is_some_and(|p| p > 8))
}

/// Decodes one frame's compressed bytes.
pub fn decode_frame(transfer_syntax: &str, frame: &[u8], shape: FrameShape) -> Result<DecodedFrame, String> {
    let bytes = match transfer_syntax {
        JPEG_LS_LOSSLESS | JPEG_LS_NEAR_LOSSLESS => jpegls::decode(frame, shape)?,
        RLE_LOSSLESS => return rle::decode(frame, shape).map(|bytes| DecodedFrame { bytes, planar: true }),
        JPEG_EXTENDED => jpeg::decode_12_bit(frame, shape)?,
        other => return Err(format!("transfer syntax {other} is not decoded here")),
    };
    Ok(DecodedFrame { bytes, planar: false })
}

/// The bytes of frame `index` of `frames` from an encapsulated Pixel Data
/// element (PS3.5 A.4): by the Basic Offset Table when there is one, one
/// fragment per frame when the counts agree, every fragment for a single
/// frame; else, for JPEG-family streams, split at the start-of-image markers.
pub fn frame_bytes(offset_table: &[u32], fragments: &[Vec<u8>], frames: u32, index: u32) -> Result<Vec<u8>, String> {
    if index >= frames {
        return Err(format!("frame {} of {frames} does not exist", index + 1));
    }
    if fragments.is_empty() {
        return Err("the encapsulated pixel data holds no fragment".to_string());
    }
    if frames == 1 {
        return Ok(fragments.concat());
    }
    if offset_table.len() == frames as usize {
        return by_offset_table(offset_table, fragments, index as usize);
    }
    if fragments.len() == frames as usize {
        return Ok(fragments[index as usize].clone());
    }
    // No usable table and more fragments than frames: a frame starts at each
    // fragment that opens with a JPEG start-of-image marker.
    let starts: Vec<usize> = (0..fragments.len()).filter(|&i| fragments[i].starts_with(&[0xFF, 0xD8])).collect();
    if starts.len() != frames as usize {
        return Err(format!(
            "{} fragments for {frames} frames and no Basic Offset Table to tell which belong to which",
            fragments.len()
        ));
    }
    let end = starts.get(index as usize + 1).copied().unwrap_or(fragments.len());
    Ok(fragments[starts[index as usize]..end].concat())
}

/// Each fragment is an 8-byte item header plus its bytes; the table holds
/// each frame's first item's offset from the first item.
fn by_offset_table(offset_table: &[u32], fragments: &[Vec<u8>], index: usize) -> Result<Vec<u8>, String> {
    let mut position = 0u64;
    let mut starts = Vec::with_capacity(fragments.len());
    for f in fragments {
        starts.push(position);
        position += 8 + f.len() as u64;
    }
    let find = |offset: u32| {
        starts
            .iter()
            .position(|&s| s == offset as u64)
            .ok_or_else(|| format!("the Basic Offset Table points at byte {offset}, where no fragment starts"))
    };
    let first = find(offset_table[index])?;
    let end = match offset_table.get(index + 1) {
        Some(&next) => find(next)?,
        None => fragments.len(),
    };
    if end <= first {
        return Err("the Basic Offset Table is not increasing".to_string());
    }
    Ok(fragments[first..end].concat())
}

/// Writes decoded samples as `bits_allocated`-bit native-order bytes.
fn samples_to_bytes(values: impl Iterator<Item = u32>, bits_allocated: u16, count: usize) -> Vec<u8> {
    let mut out = Vec::with_capacity(count * bits_allocated as usize / 8);
    for v in values {
        match bits_allocated {
            8 => out.push(v as u8),
            16 => out.extend_from_slice(&(v as u16).to_ne_bytes()),
            _ => out.extend_from_slice(&v.to_ne_bytes()),
        }
    }
    out
}

/// A header's pixel format with every bit stored, unsigned, for tests.
#[cfg(test)]
fn series_format(bits_allocated: u16, samples_per_pixel: u16) -> PixelFormat {
    PixelFormat {
        bits_allocated,
        bits_stored: bits_allocated,
        high_bit: bits_allocated - 1,
        signed: false,
        samples_per_pixel,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_follow_the_offset_table() {
        let fragments = vec![vec![1, 2], vec![3], vec![4, 5, 6]];
        // Frame 0: fragments 0 and 1 (items at 0 and 10), frame 1: fragment 2 (at 19).
        assert_eq!(frame_bytes(&[0, 19], &fragments, 2, 0).unwrap(), vec![1, 2, 3]);
        assert_eq!(frame_bytes(&[0, 19], &fragments, 2, 1).unwrap(), vec![4, 5, 6]);
        let e = frame_bytes(&[0, 11], &fragments, 2, 0).unwrap_err();
        assert!(e.contains("byte 11"), "{e}");
        assert!(frame_bytes(&[19, 0], &fragments, 2, 0).unwrap_err().contains("not increasing"));
    }

    #[test]
    fn frames_without_a_table() {
        let fragments = vec![vec![0xFF, 0xD8, 1], vec![2], vec![0xFF, 0xD8, 3]];
        assert_eq!(frame_bytes(&[], &fragments, 1, 0).unwrap(), vec![0xFF, 0xD8, 1, 2, 0xFF, 0xD8, 3]);
        assert_eq!(frame_bytes(&[], &fragments, 3, 1).unwrap(), vec![2]);
        assert_eq!(frame_bytes(&[], &fragments, 2, 0).unwrap(), vec![0xFF, 0xD8, 1, 2]);
        assert_eq!(frame_bytes(&[], &fragments, 2, 1).unwrap(), vec![0xFF, 0xD8, 3]);
        assert!(frame_bytes(&[], &fragments, 4, 0).unwrap_err().contains("4 frames"));
        assert!(frame_bytes(&[], &fragments, 2, 2).unwrap_err().contains("does not exist"));
        assert!(frame_bytes(&[], &[], 1, 0).unwrap_err().contains("no fragment"));
    }
}
