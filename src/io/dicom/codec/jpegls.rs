//! JPEG-LS (ITU-T T.87), lossless and near-lossless, with pure_jpegls.
//! Single-component frames only: colour JPEG-LS (rare in DICOM) is refused.

use super::{FrameShape, samples_to_bytes};

pub fn decode(frame: &[u8], shape: FrameShape) -> Result<Vec<u8>, String> {
    if shape.pixel.samples_per_pixel != 1 {
        return Err(format!(
            "JPEG-LS with {} samples per pixel is not supported (greyscale only)",
            shape.pixel.samples_per_pixel
        ));
    }
    let (values, width, height) =
        jpeg_ls::decode(frame, shape.columns, shape.rows).map_err(|e| format!("JPEG-LS: {e}"))?;
    if (width, height) != (shape.columns, shape.rows) || values.len() != shape.samples() {
        return Err(format!(
            "JPEG-LS: the stream is {width}×{height}, the header says {}×{}",
            shape.columns, shape.rows
        ));
    }
    Ok(samples_to_bytes(values.into_iter().map(u32::from), shape.pixel.bits_allocated, shape.samples()))
}
