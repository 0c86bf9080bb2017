//! JPEG Extended (ITU-T T.81 processes 2 and 4): 12-bit frames with
//! libjpeg-turbo-rs; 8-bit ones are left to dicom-pixeldata's decoder.

use super::{FrameShape, samples_to_bytes};

/// The sample precision in the stream's start-of-frame marker, if one is
/// found before the first scan.
pub fn precision(stream: &[u8]) -> Option<u8> {
    if !stream.starts_with(&[0xFF, 0xD8]) {
        return None;
    }
    let mut i = 2;
    while i + 4 <= stream.len() {
        if stream[i] != 0xFF {
            return None;
        }
        let marker = stream[i + 1];
        if marker == 0xFF {
            i += 1; // fill byte
            continue;
        }
        let len = u16::from_be_bytes([stream[i + 2], stream[i + 3]]) as usize;
        match marker {
            // SOF0–SOF15 less DHT (C4), JPG (C8) and DAC (CC).
            0xC0..=0xCF if !matches!(marker, 0xC4 | 0xC8 | 0xCC) => return stream.get(i + 4).copied(),
            0xDA | 0xD9 => return None,
            _ => i += 2 + len,
        }
    }
    None
}

pub fn decode_12_bit(frame: &[u8], shape: FrameShape) -> Result<Vec<u8>, String> {
    if shape.pixel.bits_allocated != 16 {
        return Err(format!(
            "a 12-bit JPEG stream needs BitsAllocated 16, the header says {}",
            shape.pixel.bits_allocated
        ));
    }
    let limits = libjpeg_turbo_rs::DecodeLimits {
        max_memory: Some(64 * shape.samples() as u64 + (1 << 20)),
        ..Default::default()
    };
    let image = libjpeg_turbo_rs::precision::decompress_12bit_with_limits(frame, &limits)
        .map_err(|e| format!("12-bit JPEG: {e}"))?;
    if (image.width, image.height) != (shape.columns as usize, shape.rows as usize)
        || image.num_components != shape.pixel.samples_per_pixel as usize
    {
        return Err(format!(
            "12-bit JPEG: the stream is {}×{} with {} component(s), the header says {}×{} with {}",
            image.width, image.height, image.num_components, shape.columns, shape.rows, shape.pixel.samples_per_pixel
        ));
    }
    // Samples are 0–4095; a signed image keeps its two's-complement bit
    // pattern in them, which the caller sign-extends from BitsStored.
    Ok(samples_to_bytes(image.data.into_iter().map(|v| v as u16 as u32), 16, shape.samples()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn precision_is_read_from_the_frame_header() {
        // SOI, an APP0 of 4 bytes, SOF1 with precision 12.
        let stream = [0xFF, 0xD8, 0xFF, 0xE0, 0x00, 0x04, 0, 0, 0xFF, 0xC1, 0x00, 0x0B, 12, 0, 1];
        assert_eq!(precision(&stream), Some(12));
        assert_eq!(precision(&stream[..10]), None);
        assert_eq!(precision(&[0xFF, 0xD8, 0xFF, 0xDA, 0, 2]), None);
        assert_eq!(precision(b"not a jpeg"), None);
    }
}
