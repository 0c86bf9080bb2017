//! Reading voxel samples from byte streams straight into typed storage,
//! so a volume is never held twice (bytes, then values) while loading.

use super::{LoadError, LoadOptions};
use crate::volume::{VoxelData, VoxelType};
use std::io::Read;
use std::path::Path;

/// Byte order of multi-byte samples in a file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Endian {
    Little,
    Big,
}

impl Endian {
    pub const NATIVE: Endian = if cfg!(target_endian = "big") { Endian::Big } else { Endian::Little };
}

impl std::str::FromStr for Endian {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.to_ascii_lowercase().as_str() {
            "little" | "le" => Ok(Endian::Little),
            "big" | "be" => Ok(Endian::Big),
            _ => Err(format!("unknown endianness '{s}' (expected little or big)")),
        }
    }
}

/// The type of the samples in a file: one penumbra stores as is, or `f64`,
/// which is narrowed to `f32` while reading (GPUs sample no doubles).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SampleType {
    Stored(VoxelType),
    F64,
}

impl SampleType {
    pub fn size_bytes(self) -> usize {
        match self {
            SampleType::Stored(t) => t.size_bytes(),
            SampleType::F64 => 8,
        }
    }

    /// The type the samples are kept in.
    pub fn storage(self) -> VoxelType {
        match self {
            SampleType::Stored(t) => t,
            SampleType::F64 => VoxelType::F32,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            SampleType::Stored(t) => t.name(),
            SampleType::F64 => "f64",
        }
    }

    /// The warning a loader attaches when it narrowed the samples.
    pub fn conversion_warning(self) -> Option<crate::volume::Warning> {
        (self == SampleType::F64).then_some(crate::volume::Warning::NarrowedToF32)
    }
}

/// Fills `buf` from `reader`; returns how many bytes were read (short at EOF).
pub fn read_fully(reader: &mut impl Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut filled = 0;
    while filled < buf.len() {
        match reader.read(&mut buf[filled..]) {
            Ok(0) => break,
            Ok(n) => filled += n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(filled)
}

/// Reads the samples of a whole volume of `dims` into a new buffer. With
/// `expect_end`, data left over after them is an error too (the header's
/// dims are wrong).
pub fn read_voxels(
    path: &Path,
    reader: &mut impl Read,
    layout: Layout,
    expect_end: bool,
) -> Result<VoxelData, LoadError> {
    let count = layout.dims.iter().product();
    let mut data = VoxelData::zeroed(layout.sample_type.storage(), count);
    read_part(path, reader, &mut data, 0, count, layout, expect_end)?;
    Ok(data)
}

/// What a file says about its samples, for filling part of a volume, and
/// the load they are read for.
#[derive(Clone, Copy)]
pub struct Layout<'a> {
    pub sample_type: SampleType,
    /// The whole volume's dims (for messages).
    pub dims: [usize; 3],
    pub endian: Endian,
    /// Its progress callback hears how far a whole-volume read is; its
    /// cancel flag stops any read.
    pub options: &'a LoadOptions,
}

/// The most bytes one read takes, so a cancel is seen within that many.
const WATCH_BYTES: usize = 4 << 20;

/// A reader that reports progress (each whole MiB) and stops once the load
/// is cancelled (checked at every read, reads at most [`WATCH_BYTES`]).
struct Watched<'a, R> {
    inner: R,
    options: &'a LoadOptions,
    /// The bytes to read when progress is reported; `None` for a part of a
    /// multi-file volume (its caller reports per file).
    total: Option<u64>,
    read: u64,
    /// The last MiB count reported.
    reported: u64,
}

/// The error a cancelled read returns, told apart in [`stream_error`].
#[derive(Debug)]
struct CancelledRead;

impl std::fmt::Display for CancelledRead {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("loading cancelled")
    }
}

impl std::error::Error for CancelledRead {}

impl<R: Read> Read for Watched<'_, R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        if self.options.cancelled() {
            return Err(std::io::Error::other(CancelledRead));
        }
        let len = buf.len().min(WATCH_BYTES);
        let n = self.inner.read(&mut buf[..len])?;
        self.read += n as u64;
        if let Some(total) = self.total {
            // Whole MiB as they pass, and the last one at the end.
            let total_mib = total.div_ceil(1 << 20);
            let done = if self.read >= total { total_mib } else { self.read >> 20 };
            if done > self.reported {
                self.reported = done;
                self.options.report("reading voxels (MiB)", done, total_mib);
            }
        }
        Ok(n)
    }
}

/// Fills voxels `first .. first + count` of `data` from `reader`.
pub fn read_part(
    path: &Path,
    reader: &mut impl Read,
    data: &mut VoxelData,
    first: usize,
    count: usize,
    layout: Layout,
    expect_end: bool,
) -> Result<(), LoadError> {
    let size = layout.sample_type.size_bytes();
    let whole = first == 0 && count == data.len();
    let total = whole.then_some((count * size) as u64);
    let reader = &mut Watched { inner: reader, options: layout.options, total, read: 0, reported: 0 };
    let mismatch = |actual: u64| LoadError::DataLength {
        path: path.to_path_buf(),
        dims: layout.dims,
        sample_type: layout.sample_type.name().to_string(),
        expected: (count * size) as u64,
        actual,
    };
    let got = match (layout.sample_type, data) {
        (SampleType::F64, VoxelData::F32(values)) => {
            read_f64_as_f32(reader, &mut values[first..first + count], layout.endian)
        }
        (SampleType::Stored(_), data) => {
            let bytes = &mut data.as_bytes_mut()[first * size..(first + count) * size];
            let got = read_fully(reader, bytes);
            if layout.endian != Endian::NATIVE && size > 1 {
                swap_in_place(bytes, size);
            }
            got
        }
        (SampleType::F64, _) => unreachable!("f64 samples are always stored as f32"),
    }
    .map_err(|e| stream_error(path, e))?;
    if got < count * size {
        return Err(mismatch(got as u64));
    }
    if expect_end {
        let extra =
            std::io::copy(&mut reader.take(1 << 30), &mut std::io::sink()).map_err(|e| stream_error(path, e))?;
        if extra > 0 {
            return Err(mismatch(got as u64 + extra));
        }
    }
    Ok(())
}

fn swap_in_place(bytes: &mut [u8], size: usize) {
    use rayon::prelude::*;
    bytes.par_chunks_mut(size).for_each(|sample| sample.reverse());
}

/// Reads doubles in blocks and narrows them, so no f64 copy of the volume exists.
fn read_f64_as_f32(reader: &mut impl Read, out: &mut [f32], endian: Endian) -> std::io::Result<usize> {
    let mut block = vec![0u8; 8 << 13];
    let mut total = 0;
    for chunk in out.chunks_mut(block.len() / 8) {
        let want = chunk.len() * 8;
        let got = read_fully(reader, &mut block[..want])?;
        for (v, bytes) in chunk.iter_mut().zip(block[..got].chunks_exact(8)) {
            let b: [u8; 8] = bytes.try_into().expect("chunks_exact(8)");
            *v = match endian {
                Endian::Little => f64::from_le_bytes(b),
                Endian::Big => f64::from_be_bytes(b),
            } as f32;
        }
        total += got;
        if got < want {
            break;
        }
    }
    Ok(total)
}

/// Decompression errors surface as `io::Error`s; say which file and that
/// the stream (not the disk) is at fault.
fn stream_error(path: &Path, e: std::io::Error) -> LoadError {
    if e.get_ref().is_some_and(|inner| inner.is::<CancelledRead>()) {
        return LoadError::Cancelled { path: path.to_path_buf() };
    }
    match e.kind() {
        std::io::ErrorKind::InvalidInput | std::io::ErrorKind::InvalidData => {
            LoadError::invalid(path, format!("corrupt compressed data: {e}"))
        }
        std::io::ErrorKind::UnexpectedEof => LoadError::invalid(path, format!("compressed data ends early: {e}")),
        _ => LoadError::io(path, e),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn read(bytes: &[u8], t: SampleType, dims: [usize; 3], endian: Endian, end: bool) -> Result<VoxelData, LoadError> {
        let options = LoadOptions::default();
        let layout = Layout { sample_type: t, dims, endian, options: &options };
        read_voxels(Path::new("t"), &mut &bytes[..], layout, end)
    }

    #[test]
    fn whole_volume_reads_report_progress_and_stop_when_cancelled() {
        use std::sync::atomic::{AtomicBool, Ordering};
        use std::sync::{Arc, Mutex};
        let bytes = vec![7u8; 9 << 20];
        let seen = Arc::new(Mutex::new(Vec::new()));
        let cancel = Arc::new(AtomicBool::new(false));
        let (sink, flag) = (seen.clone(), cancel.clone());
        let options = LoadOptions {
            progress: Some(Arc::new(move |p: super::super::Progress| sink.lock().unwrap().push((p.done, p.total)))),
            cancel: Some(cancel.clone()),
            ..Default::default()
        };
        let layout = Layout {
            sample_type: SampleType::Stored(VoxelType::U8),
            dims: [1024, 1024, 9],
            endian: Endian::Little,
            options: &options,
        };
        read_voxels(Path::new("v.raw"), &mut &bytes[..], layout, true).unwrap();
        let reports = seen.lock().unwrap().clone();
        // Reads of at most 4 MiB: a report as each one ends, the last at the end, none after.
        assert_eq!(reports, [(4, 9), (8, 9), (9, 9)]);
        // A volume of 1.5 MiB, read at once, ends on 2 of 2.
        seen.lock().unwrap().clear();
        let layout15 = Layout { dims: [1024, 1536, 1], ..layout };
        read_voxels(Path::new("v.raw"), &mut &bytes[..3 << 19], layout15, true).unwrap();
        assert_eq!(*seen.lock().unwrap(), [(2, 2)]);
        // Cancelled once the first MiB is in: the read stops with the file named.
        let options = LoadOptions {
            progress: Some(Arc::new(move |_| flag.store(true, Ordering::Relaxed))),
            cancel: Some(cancel.clone()),
            ..Default::default()
        };
        cancel.store(false, Ordering::Relaxed);
        let layout = Layout { options: &options, ..layout };
        let mut reader = &bytes[..];
        let e = read_voxels(Path::new("v.raw"), &mut reader, layout, true).unwrap_err();
        assert!(matches!(e, LoadError::Cancelled { .. }) && e.to_string().starts_with("v.raw"), "{e}");
        assert!(reader.len() >= 4 << 20, "{} bytes left: the read went on", reader.len());
    }

    #[test]
    fn reads_big_endian_into_native_values() {
        let bytes = [0x01u8, 0x02, 0xff, 0xfe];
        let d = read(&bytes, SampleType::Stored(VoxelType::I16), [2, 1, 1], Endian::Big, true).unwrap();
        assert_eq!(d, VoxelData::I16(vec![0x0102, -2]));
    }

    #[test]
    fn narrows_doubles_of_either_byte_order() {
        let mut le = Vec::new();
        let mut be = Vec::new();
        for v in [1.5f64, -2.0, 1e10] {
            le.extend(v.to_le_bytes());
            be.extend(v.to_be_bytes());
        }
        let want = VoxelData::F32(vec![1.5, -2.0, 1e10]);
        assert_eq!(read(&le, SampleType::F64, [3, 1, 1], Endian::Little, true).unwrap(), want);
        assert_eq!(read(&be, SampleType::F64, [3, 1, 1], Endian::Big, true).unwrap(), want);
        let e = read(&le[..20], SampleType::F64, [3, 1, 1], Endian::Little, true).unwrap_err();
        assert!(matches!(e, LoadError::DataLength { expected: 24, actual: 20, .. }), "{e}");
    }

    #[test]
    fn short_and_long_data_are_errors() {
        let bytes = [0u8; 5];
        let u16s = SampleType::Stored(VoxelType::U16);
        let e = read(&bytes, u16s, [3, 1, 1], Endian::Little, true).unwrap_err();
        assert!(matches!(e, LoadError::DataLength { expected: 6, actual: 5, .. }), "{e}");
        let e = read(&bytes, u16s, [2, 1, 1], Endian::Little, true).unwrap_err();
        assert!(matches!(e, LoadError::DataLength { expected: 4, actual: 5, .. }), "{e}");
        // Without `expect_end` trailing bytes are fine (e.g. a footer).
        assert!(read(&bytes, u16s, [2, 1, 1], Endian::Little, false).is_ok());
    }
}
