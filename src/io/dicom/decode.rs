//! Pixel decoding: fills a planned volume slice by slice, files in
//! parallel, each decoded straight into its place in the volume.

use super::codec::{self, FrameShape};
use super::series::{PixelFormat, RescalePlan, SeriesPlan, SliceHeader};
use crate::io::{LoadError, LoadOptions, error_chain};
use crate::volume::{Rescale, Voxel, VoxelData};
use dicom_pixeldata::PixelDecoder;
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// Decodes every slot of `plan` into a buffer of `plan.voxel_type`.
pub fn decode(plan: &SeriesPlan, options: &LoadOptions) -> Result<VoxelData, LoadError> {
    let slice_len = plan.dims[0] * plan.dims[1];
    let mut data = VoxelData::zeroed(plan.voxel_type, slice_len * plan.dims[2]);
    crate::with_voxels!(&mut data, |values| decode_into(plan, values, slice_len, options))?;
    Ok(data)
}

/// One frame to decode and where it goes.
struct Target<'a, T> {
    slice: &'a SliceHeader,
    out: &'a mut [T],
}

fn decode_into<T: Voxel>(
    plan: &SeriesPlan,
    values: &mut [T],
    slice_len: usize,
    options: &LoadOptions,
) -> Result<(), LoadError> {
    let mut by_file: BTreeMap<&PathBuf, Vec<Target<T>>> = BTreeMap::new();
    for (slot, out) in plan.slots.iter().zip(values.chunks_mut(slice_len)) {
        if let Some(slice) = slot {
            by_file.entry(&slice.path).or_default().push(Target { slice, out });
        }
    }
    let total = plan.slots.len() as u64;
    let done = AtomicU64::new(0);
    let convert = Conversion::of(&plan.rescale);
    by_file.into_par_iter().try_for_each(|(path, targets)| {
        options.check_cancelled(path)?;
        let unreadable = |e: dicom_object::ReadError| {
            LoadError::invalid(path, format!("unreadable DICOM file: {}", error_chain(&e)))
        };
        let obj = match targets.first().and_then(|t| t.slice.valid_len) {
            // Junk after the data set: read only the DICOM before it.
            Some(len) => {
                use std::io::{Read, Seek};
                let mut file = std::io::BufReader::new(crate::io::open_source(path)?);
                file.seek(std::io::SeekFrom::Start(128)).map_err(|e| LoadError::io(path, e))?;
                dicom_object::OpenFileOptions::new().from_reader(file.take(len - 128)).map_err(unreadable)?
            }
            None => dicom_object::OpenFileOptions::new().open_file(path).map_err(unreadable)?,
        };
        targets.into_par_iter().try_for_each(|t| {
            let frame = if t.slice.frames_in_file > 1 { Some(t.slice.frame) } else { None };
            with_frame(&obj, path, t.slice, frame, |bytes, planar| {
                let luminance_only = t.slice.photometric.starts_with("YBR");
                let layout = SampleLayout { format: t.slice.pixel, planar, luminance_only };
                fill(path, frame, bytes, layout, convert.rescale(t.slice), t.out)
            })?;
            let n = done.fetch_add(1, Ordering::Relaxed) + 1;
            options.report("decoding slices", n, total);
            Ok(())
        })
    })?;
    if plan.slots.iter().any(Option::is_none) {
        fill_gaps(plan, values, slice_len);
    }
    Ok(())
}

/// Decodes one frame with penumbra's own codecs where they apply
/// ([`codec::decodes_frame`]), with dicom-pixeldata's otherwise, and hands
/// `use_samples` its samples (`bits_allocated` bits each, native byte
/// order) and whether colour planes follow one another (Planar
/// Configuration 1), where the decoder left them.
fn with_frame(
    obj: &dicom_object::DefaultDicomObject,
    path: &Path,
    slice: &SliceHeader,
    frame: Option<u32>,
    use_samples: impl FnOnce(&[u8], bool) -> Result<(), LoadError>,
) -> Result<(), LoadError> {
    let failed = |what: String| LoadError::invalid(path, format!("{}: {what}", frame_name(frame)));
    if let Some(stream) = encapsulated_frame(obj, slice).map_err(failed)?
        && codec::decodes_frame(&slice.transfer_syntax, &stream)
    {
        let shape = FrameShape { rows: slice.rows, columns: slice.columns, pixel: slice.pixel };
        // Pure Rust, and checked, but a panic would still be this file's error.
        let decoded = crate::panics::quietly(|| codec::decode_frame(&slice.transfer_syntax, &stream, shape))
            .map_err(|what| failed(format!("the pixel data is corrupt (the decoder failed: {what})")))?
            .map_err(|e| failed(format!("cannot decode pixel data: {e}")))?;
        return use_samples(&decoded.bytes, decoded.planar);
    }
    // The codecs (dicom-rs's own and the C library behind it) are not all
    // hardened: an RLE stream cut short made one index past its buffer
    // (found by tests/corrupt_corpus.rs). A panic in a decoder is this
    // file's error, not the viewer's crash.
    let decode = || match frame {
        Some(f) => obj.decode_pixel_data_frame(f),
        None => obj.decode_pixel_data(),
    };
    let decoded = crate::panics::quietly(decode)
        .map_err(|what| failed(format!("the pixel data is corrupt (the decoder failed: {what})")))?
        .map_err(|e| failed(format!("cannot decode pixel data: {}", error_chain(&e))))?;
    let bytes = decoded.frame_data(0).map_err(|e| failed(error_chain(&e)))?;
    use_samples(bytes, decoded.planar_configuration() == dicom_pixeldata::PlanarConfiguration::PixelFirst)
}

/// The compressed bytes of the slice's frame, for encapsulated transfer
/// syntaxes penumbra may decode itself; `None` for the others.
fn encapsulated_frame(obj: &dicom_object::DefaultDicomObject, slice: &SliceHeader) -> Result<Option<Vec<u8>>, String> {
    use dicom_core::value::Value;
    if !codec::may_decode(&slice.transfer_syntax) {
        return Ok(None);
    }
    let element = obj.element(dicom_dictionary_std::tags::PIXEL_DATA).map_err(|_| "no Pixel Data".to_string())?;
    match element.value() {
        Value::PixelSequence(seq) => {
            codec::frame_bytes(seq.offset_table(), seq.fragments(), slice.frames_in_file, slice.frame).map(Some)
        }
        _ => Err(format!("transfer syntax {} needs encapsulated pixel data", slice.transfer_syntax)),
    }
}

/// Missing slices get the lowest decoded value: visibly empty, and no
/// value outside the data's range.
fn fill_gaps<T: Voxel>(plan: &SeriesPlan, values: &mut [T], slice_len: usize) {
    let min = |a: T, b: T| if b < a { b } else { a };
    let lowest = values
        .par_chunks(slice_len)
        .zip(plan.slots.par_iter())
        .filter(|(_, slot)| slot.is_some())
        .filter_map(|(chunk, _)| chunk.iter().copied().reduce(min))
        .reduce_with(min);
    let Some(lowest) = lowest else { return };
    for (slot, out) in plan.slots.iter().zip(values.chunks_mut(slice_len)) {
        if slot.is_none() {
            out.fill(lowest);
        }
    }
}

fn frame_name(frame: Option<u32>) -> String {
    match frame {
        Some(f) => format!("frame {}", f + 1),
        None => "image".to_string(),
    }
}

/// Whether stored values are copied or mapped to physical ones per slice.
enum Conversion {
    Stored,
    Physical,
}

impl Conversion {
    fn of(plan: &RescalePlan) -> Conversion {
        match plan {
            RescalePlan::Uniform(_) => Conversion::Stored,
            RescalePlan::PerSlice(_) => Conversion::Physical,
        }
    }

    fn rescale(&self, slice: &SliceHeader) -> Option<Rescale> {
        match self {
            Conversion::Stored => None,
            Conversion::Physical => Some(slice.rescale.unwrap_or_default()),
        }
    }
}

#[derive(Clone, Copy)]
struct SampleLayout {
    format: PixelFormat,
    /// Colour planes one after the other (Planar Configuration 1).
    planar: bool,
    /// YBR colour: the first sample is already the luminance.
    luminance_only: bool,
}

/// Converts one decoded frame (native byte order, `bits_allocated` per
/// sample) into stored values: masks to BitsStored below HighBit and
/// sign-extends (C.7.6.3.1.1); colour becomes Rec. 601 luma.
fn fill<T: Voxel>(
    path: &Path,
    frame: Option<u32>,
    bytes: &[u8],
    layout: SampleLayout,
    rescale: Option<Rescale>,
    out: &mut [T],
) -> Result<(), LoadError> {
    let f = layout.format;
    let bytes_per_sample = f.bits_allocated as usize / 8;
    let samples = f.samples_per_pixel as usize;
    let expected = out.len() * samples * bytes_per_sample;
    if bytes.len() < expected {
        return Err(LoadError::invalid(
            path,
            format!(
                "{}: pixel data holds {} bytes, {} expected for {} pixels",
                frame_name(frame),
                bytes.len(),
                expected,
                out.len()
            ),
        ));
    }
    let shift = (f.high_bit + 1 - f.bits_stored) as u32;
    let mask: u64 = if f.bits_stored >= 32 { u32::MAX as u64 } else { (1u64 << f.bits_stored) - 1 };
    let sign_bit = 1u64 << (f.bits_stored - 1);
    let sample = |index: usize| -> f64 {
        let o = index * bytes_per_sample;
        let raw = match bytes_per_sample {
            1 => bytes[o] as u64,
            2 => u16::from_ne_bytes([bytes[o], bytes[o + 1]]) as u64,
            _ => u32::from_ne_bytes([bytes[o], bytes[o + 1], bytes[o + 2], bytes[o + 3]]) as u64,
        };
        let v = (raw >> shift) & mask;
        if f.signed && v & sign_bit != 0 { v as f64 - (mask + 1) as f64 } else { v as f64 }
    };
    let n = out.len();
    out.par_iter_mut().enumerate().for_each(|(i, o)| {
        let stored = if samples == 1 || layout.luminance_only {
            sample(if layout.planar { i } else { i * samples })
        } else {
            let (r, g, b) = if layout.planar {
                (sample(i), sample(n + i), sample(2 * n + i))
            } else {
                (sample(3 * i), sample(3 * i + 1), sample(3 * i + 2))
            };
            (0.299 * r + 0.587 * g + 0.114 * b).round()
        };
        *o = T::from_f64(match rescale {
            Some(r) => r.apply(stored),
            None => stored,
        });
    });
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn layout(bits_allocated: u16, bits_stored: u16, high_bit: u16, signed: bool) -> SampleLayout {
        SampleLayout {
            format: PixelFormat { bits_allocated, bits_stored, high_bit, signed, samples_per_pixel: 1 },
            planar: false,
            luminance_only: false,
        }
    }

    #[test]
    fn twelve_bit_signed_values_are_sign_extended() {
        // 0x0FFF in 12 bits is −1; 0x0800 is −2048; the top nibble is noise.
        let bytes: Vec<u8> = [0xFFFFu16, 0xF800, 0x07FF].iter().flat_map(|v| v.to_ne_bytes()).collect();
        let mut out = vec![0i16; 3];
        fill(Path::new("t"), None, &bytes, layout(16, 12, 11, true), None, &mut out).unwrap();
        assert_eq!(out, vec![-1, -2048, 2047]);
    }

    #[test]
    fn high_bit_above_bits_stored_shifts() {
        // 12 bits stored in bits 4..15.
        let bytes: Vec<u8> = [0x1230u16].iter().flat_map(|v| v.to_ne_bytes()).collect();
        let mut out = vec![0u16; 1];
        fill(Path::new("t"), None, &bytes, layout(16, 12, 15, false), None, &mut out).unwrap();
        assert_eq!(out, vec![0x123]);
    }

    #[test]
    fn rescale_and_colour() {
        let bytes: Vec<u8> = [100u16, 200].iter().flat_map(|v| v.to_ne_bytes()).collect();
        let mut out = vec![0i16; 2];
        let r = Rescale { slope: 2.0, intercept: -1000.0 };
        fill(Path::new("t"), None, &bytes, layout(16, 16, 15, false), Some(r), &mut out).unwrap();
        assert_eq!(out, vec![-800, -600]);
        let mut rgb = layout(8, 8, 7, false);
        rgb.format.samples_per_pixel = 3;
        let mut out = vec![0u8; 2];
        fill(Path::new("t"), None, &[255, 255, 255, 255, 0, 0], rgb, None, &mut out).unwrap();
        assert_eq!(out, vec![255, 76]);
    }

    #[test]
    fn short_frames_are_errors() {
        let mut out = vec![0u16; 4];
        let e = fill(Path::new("x.dcm"), Some(2), &[0; 6], layout(16, 16, 15, false), None, &mut out).unwrap_err();
        assert!(e.to_string().contains("x.dcm: frame 3: pixel data holds 6 bytes, 8 expected"), "{e}");
    }
}
