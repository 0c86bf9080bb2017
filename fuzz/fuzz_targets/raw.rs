#![no_main]
//! Raw voxels with a header to skip: the first 8 bytes choose the layout
//! (dims 1–64 per axis, voxel type, endianness, header bytes), the rest is the file.

#[path = "common.rs"]
mod common;

use penumbra::io::{Endian, LoadOptions, RawOptions};
use penumbra::volume::VoxelType;

const TYPES: [VoxelType; 7] =
    [VoxelType::U8, VoxelType::I8, VoxelType::U16, VoxelType::I16, VoxelType::U32, VoxelType::I32, VoxelType::F32];

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    if data.len() < 8 {
        return;
    }
    let dims = [data[0] as u64 % 64 + 1, data[1] as u64 % 64 + 1, data[2] as u64 % 64 + 1];
    let mut raw = RawOptions::new(dims, TYPES[data[3] as usize % TYPES.len()]);
    raw.endian = if data[4] & 1 == 0 { Endian::Little } else { Endian::Big };
    raw.header_bytes = u16::from_le_bytes([data[5], data[6]]) as u64;
    let path = common::write("input.raw", &data[8..]);
    let options = LoadOptions { raw: Some(raw), ..common::options() };
    let _ = penumbra::io::load(&path, &options);
});
