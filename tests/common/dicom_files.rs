//! DICOM files the codec tests write themselves: images of any bit depth,
//! single- or multi-frame, natively or RLE-encoded, and the RT Dose grid.

use dicom_core::value::{PixelFragmentSequence, PrimitiveValue};
use dicom_core::{DataElement, Tag, VR};
use dicom_dictionary_std::{tags, uids};
use dicom_object::mem::InMemDicomObject;
use dicom_object::meta::FileMetaTableBuilder;
use std::path::Path;

/// An image's size and sample format; `values` are stored values, frame
/// after frame, row by row.
pub struct Image<'a> {
    pub rows: u16,
    pub columns: u16,
    pub frames: u32,
    pub bits_allocated: u16,
    pub bits_stored: u16,
    pub signed: bool,
    pub values: &'a [u32],
}

#[derive(Clone, Copy, PartialEq)]
pub enum Encoding {
    Native,
    Rle,
}

fn put(obj: &mut InMemDicomObject, tag: Tag, vr: VR, value: PrimitiveValue) {
    obj.put(DataElement::new(tag, vr, value));
}

fn strs(values: &[f64]) -> PrimitiveValue {
    PrimitiveValue::Strs(values.iter().map(|v| v.to_string()).collect())
}

/// Writes `image` with the attributes `extra` adds (modality, geometry, …).
pub fn write(
    path: &Path,
    image: &Image,
    encoding: Encoding,
    sop_class: &str,
    extra: impl FnOnce(&mut InMemDicomObject),
) {
    let mut obj = InMemDicomObject::new_empty();
    put(&mut obj, tags::SOP_CLASS_UID, VR::UI, PrimitiveValue::from(sop_class));
    put(&mut obj, tags::SOP_INSTANCE_UID, VR::UI, PrimitiveValue::from("2.25.1234567.1"));
    put(&mut obj, tags::SERIES_INSTANCE_UID, VR::UI, PrimitiveValue::from("2.25.1234567"));
    put(&mut obj, tags::ROWS, VR::US, PrimitiveValue::from(image.rows));
    put(&mut obj, tags::COLUMNS, VR::US, PrimitiveValue::from(image.columns));
    put(&mut obj, tags::SAMPLES_PER_PIXEL, VR::US, PrimitiveValue::from(1u16));
    put(&mut obj, tags::PHOTOMETRIC_INTERPRETATION, VR::CS, PrimitiveValue::from("MONOCHROME2"));
    put(&mut obj, tags::BITS_ALLOCATED, VR::US, PrimitiveValue::from(image.bits_allocated));
    put(&mut obj, tags::BITS_STORED, VR::US, PrimitiveValue::from(image.bits_stored));
    put(&mut obj, tags::HIGH_BIT, VR::US, PrimitiveValue::from(image.bits_stored - 1));
    put(&mut obj, tags::PIXEL_REPRESENTATION, VR::US, PrimitiveValue::from(image.signed as u16));
    if image.frames > 1 {
        put(&mut obj, tags::NUMBER_OF_FRAMES, VR::IS, PrimitiveValue::from(image.frames.to_string()));
    }
    extra(&mut obj);
    let bytes_per_sample = image.bits_allocated as usize / 8;
    let transfer_syntax = match encoding {
        Encoding::Native => {
            let bytes: Vec<u8> =
                image.values.iter().flat_map(|v| v.to_le_bytes()[..bytes_per_sample].to_vec()).collect();
            let vr = if image.bits_allocated == 8 { VR::OB } else { VR::OW };
            put(&mut obj, tags::PIXEL_DATA, vr, PrimitiveValue::U8(bytes.into()));
            uids::EXPLICIT_VR_LITTLE_ENDIAN
        }
        Encoding::Rle => {
            let per_frame = image.rows as usize * image.columns as usize;
            let fragments: Vec<Vec<u8>> =
                image.values.chunks(per_frame).map(|frame| rle_frame(frame, bytes_per_sample)).collect();
            let seq = PixelFragmentSequence::new(Vec::<u32>::new(), fragments);
            obj.put(DataElement::new(tags::PIXEL_DATA, VR::OB, seq));
            uids::RLE_LOSSLESS
        }
    };
    let file = obj
        .with_meta(
            FileMetaTableBuilder::new()
                .transfer_syntax(transfer_syntax)
                .media_storage_sop_class_uid(sop_class)
                .media_storage_sop_instance_uid("2.25.1234567.1"),
        )
        .unwrap();
    file.write_to_file(path).unwrap();
}

/// One RLE frame (PS3.5 G.3): a segment per byte of the sample, most
/// significant first, each PackBits-encoded with repeat and literal runs.
pub fn rle_frame(values: &[u32], bytes_per_sample: usize) -> Vec<u8> {
    let segments: Vec<Vec<u8>> = (0..bytes_per_sample)
        .map(|b| {
            let shift = 8 * (bytes_per_sample - 1 - b);
            let mut s = pack_bits(&values.iter().map(|v| (v >> shift) as u8).collect::<Vec<u8>>());
            if s.len() % 2 == 1 {
                s.push(0x80); // segments are padded to even length with a no-op
            }
            s
        })
        .collect();
    let mut header = vec![0u8; 64];
    header[..4].copy_from_slice(&(segments.len() as u32).to_le_bytes());
    let mut offset = 64u32;
    for (i, s) in segments.iter().enumerate() {
        header[4 + 4 * i..8 + 4 * i].copy_from_slice(&offset.to_le_bytes());
        offset += s.len() as u32;
    }
    header.extend(segments.concat());
    header
}

/// PackBits: runs of 3 or more equal bytes as repeats, the rest as literals.
fn pack_bits(bytes: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    let mut literal: Vec<u8> = Vec::new();
    let flush = |literal: &mut Vec<u8>, out: &mut Vec<u8>| {
        for chunk in literal.chunks(128) {
            out.push((chunk.len() - 1) as u8);
            out.extend_from_slice(chunk);
        }
        literal.clear();
    };
    let mut i = 0;
    while i < bytes.len() {
        let run = bytes[i..].iter().take(128).take_while(|&&b| b == bytes[i]).count();
        if run >= 3 {
            flush(&mut literal, &mut out);
            out.push((1 - run as i32) as i8 as u8);
            out.push(bytes[i]);
            i += run;
        } else {
            literal.push(bytes[i]);
            i += 1;
        }
    }
    flush(&mut literal, &mut out);
    out
}

/// RT Dose storage (PS3.3 A.18).
pub const RT_DOSE_STORAGE: &str = "1.2.840.10008.5.1.4.1.1.481.2";

/// The RT Dose of the tests: a 32-bit grid of 12 × 10 pixels × 6 frames,
/// 2.5 × 3 mm pixels, frames 5 mm apart from (−40, −30, 12) mm, dose
/// scaled by 1e-6 Gy per stored unit; stored value of voxel (i, j, k) is
/// `dose_stored(i, j, k)`.
pub struct RtDose;

impl RtDose {
    pub const COLUMNS: u16 = 12;
    pub const ROWS: u16 = 10;
    pub const FRAMES: u32 = 6;
    pub const SCALING: f64 = 1e-6;
    pub const ORIGIN: [f64; 3] = [-40.0, -30.0, 12.0];

    pub fn stored(i: u32, j: u32, k: u32) -> u32 {
        // Up to ≈ 70 Gy: values above 2^16 need the 32 bits.
        (70_000_000.0
            * (-((i as f64 - 6.0).powi(2) + (j as f64 - 5.0).powi(2) + (k as f64 - 2.0).powi(2)) / 20.0).exp())
            as u32
    }

    pub fn values() -> Vec<u32> {
        let mut v = Vec::new();
        for k in 0..Self::FRAMES {
            for j in 0..Self::ROWS as u32 {
                for i in 0..Self::COLUMNS as u32 {
                    v.push(Self::stored(i, j, k));
                }
            }
        }
        v
    }

    /// Writes the grid; `offsets` is Grid Frame Offset Vector.
    pub fn write(path: &Path, encoding: Encoding, offsets: &[f64]) {
        let values = Self::values();
        let image = Image {
            rows: Self::ROWS,
            columns: Self::COLUMNS,
            frames: Self::FRAMES,
            bits_allocated: 32,
            bits_stored: 32,
            signed: false,
            values: &values,
        };
        write(path, &image, encoding, RT_DOSE_STORAGE, |obj| {
            put(obj, tags::MODALITY, VR::CS, PrimitiveValue::from("RTDOSE"));
            put(obj, tags::IMAGE_POSITION_PATIENT, VR::DS, strs(&Self::ORIGIN));
            put(obj, tags::IMAGE_ORIENTATION_PATIENT, VR::DS, strs(&[1.0, 0.0, 0.0, 0.0, 1.0, 0.0]));
            put(obj, tags::PIXEL_SPACING, VR::DS, strs(&[3.0, 2.5]));
            put(
                obj,
                tags::FRAME_INCREMENT_POINTER,
                VR::AT,
                PrimitiveValue::Tags(vec![tags::GRID_FRAME_OFFSET_VECTOR].into()),
            );
            put(obj, tags::GRID_FRAME_OFFSET_VECTOR, VR::DS, strs(offsets));
            put(obj, tags::DOSE_GRID_SCALING, VR::DS, strs(&[Self::SCALING]));
            put(obj, tags::DOSE_UNITS, VR::CS, PrimitiveValue::from("GY"));
            put(obj, tags::DOSE_TYPE, VR::CS, PrimitiveValue::from("PHYSICAL"));
            put(obj, tags::DOSE_SUMMATION_TYPE, VR::CS, PrimitiveValue::from("PLAN"));
        });
    }
}
