//! A check of a DICOM file's element structure before dicom-rs reads it:
//! every declared value length must fit in what is left of the file.
//! dicom-rs allocates a value's declared length before reading it, so one
//! lying length (a flipped byte, a misaligned odd length, junk appended to
//! the file) cost gigabytes and seconds; found by `tests/corrupt_corpus.rs`.
//!
//! The walk reads element headers and seeks over values; it steps into
//! sequences and items instead of over them, so nested lengths are checked
//! too. Junk after a complete Pixel Data element is cut off with a warning.

use crate::io::LoadError;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::Path;

/// What the walk found.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Structure {
    /// Bytes of well-formed DICOM from the start of the file.
    pub valid_len: u64,
    /// Bytes after them that are not DICOM elements (after the pixel data).
    pub trailing: u64,
}

const PIXEL_DATA: (u16, u16) = (0x7FE0, 0x0010);
const UNDEFINED: u32 = 0xFFFF_FFFF;

#[derive(Clone, Copy, PartialEq)]
enum Encoding {
    ExplicitLe,
    ImplicitLe,
    ExplicitBe,
}

fn long_vr(vr: [u8; 2]) -> bool {
    matches!(&vr, b"OB" | b"OD" | b"OF" | b"OL" | b"OV" | b"OW" | b"SQ" | b"SV" | b"UC" | b"UN" | b"UR" | b"UT" | b"UV")
}

struct Header {
    tag: (u16, u16),
    vr: Option<[u8; 2]>,
    len: u32,
}

fn read_header<R: Read>(r: &mut R, enc: Encoding) -> std::io::Result<Option<Header>> {
    let mut t = [0u8; 4];
    match r.read(&mut t[..1])? {
        0 => return Ok(None),
        _ => r.read_exact(&mut t[1..])?,
    }
    let be = enc == Encoding::ExplicitBe;
    let u16_of = |b: [u8; 2]| if be { u16::from_be_bytes(b) } else { u16::from_le_bytes(b) };
    let u32_of = |b: [u8; 4]| if be { u32::from_be_bytes(b) } else { u32::from_le_bytes(b) };
    let tag = (u16_of([t[0], t[1]]), u16_of([t[2], t[3]]));
    let mut four = [0u8; 4];
    // Items and delimiters have no VR in any encoding.
    if tag.0 == 0xFFFE || enc == Encoding::ImplicitLe {
        r.read_exact(&mut four)?;
        return Ok(Some(Header { tag, vr: None, len: u32_of(four) }));
    }
    let mut vr = [0u8; 2];
    r.read_exact(&mut vr)?;
    let len = if long_vr(vr) {
        r.read_exact(&mut [0u8; 2])?;
        r.read_exact(&mut four)?;
        u32_of(four)
    } else {
        let mut two = [0u8; 2];
        r.read_exact(&mut two)?;
        u16_of(two) as u32
    };
    Ok(Some(Header { tag, vr: Some(vr), len }))
}

/// Walks `path` (a file with a DICM preamble) and checks every length.
pub fn check(path: &Path, transfer_syntax: &str) -> Result<Structure, LoadError> {
    let file = crate::io::open_source(path)?;
    let size = file.metadata().map_err(|e| LoadError::io(path, e))?.len();
    let mut r = BufReader::new(file);
    r.seek(SeekFrom::Start(132)).map_err(|e| LoadError::io(path, e))?;
    let body = match transfer_syntax {
        "1.2.840.10008.1.2" => Encoding::ImplicitLe,
        "1.2.840.10008.1.2.2" => Encoding::ExplicitBe,
        // A deflated data set cannot be walked without inflating it; its
        // inflater reads what is there and stops.
        "1.2.840.10008.1.2.1.99" => return Ok(Structure { valid_len: size, trailing: 0 }),
        _ => Encoding::ExplicitLe,
    };
    let mut pos = 132u64;
    let mut pixel_data_done = false;
    // Undefined-length Pixel Data: its fragments run until a sequence delimiter.
    let mut in_encapsulated = false;
    loop {
        let start = pos;
        let in_meta = {
            // Peek the group: the meta group is explicit little endian.
            let mut g = [0u8; 2];
            match r.read(&mut g[..1]) {
                Ok(0) => return Ok(Structure { valid_len: pos, trailing: 0 }),
                Ok(_) => {}
                Err(e) => return Err(LoadError::io(path, e)),
            }
            let second = r.read_exact(&mut g[1..]);
            r.seek(SeekFrom::Start(start)).map_err(|e| LoadError::io(path, e))?;
            second.is_ok() && u16::from_le_bytes(g) == 0x0002
        };
        let enc = if in_meta { Encoding::ExplicitLe } else { body };
        let done = pixel_data_done;
        let bad = |what: String| {
            if done {
                Ok(Structure { valid_len: start, trailing: size - start })
            } else {
                Err(LoadError::invalid(path, format!("corrupt DICOM structure at byte {start}: {what}")))
            }
        };
        let header = match read_header(&mut r, enc) {
            Ok(Some(h)) => h,
            Ok(None) => return Ok(Structure { valid_len: pos, trailing: 0 }),
            Err(_) => return bad(format!("an element header cut short ({} bytes left)", size - start)),
        };
        let header_len = r.stream_position().map_err(|e| LoadError::io(path, e))? - start;
        pos = start + header_len;
        let left = size - pos;
        let (g, e) = header.tag;
        let sequence = header.vr == Some(*b"SQ") || (header.vr.is_none() && header.len == UNDEFINED && g != 0xFFFE);
        let item = g == 0xFFFE;
        if header.tag == PIXEL_DATA && header.len == UNDEFINED {
            in_encapsulated = true;
            continue;
        }
        if item && e == 0xE0DD && in_encapsulated {
            in_encapsulated = false;
            pixel_data_done = true;
        }
        if header.len == UNDEFINED {
            if header.vr == Some(*b"UN") {
                // Undefined-length UN holds implicit-VR content; dicom-rs
                // handles it, and the walk stops checking here.
                return Ok(Structure { valid_len: size, trailing: 0 });
            }
            if sequence || item {
                continue;
            }
            return bad(format!("element ({g:04X},{e:04X}) has an undefined length"));
        }
        // Items (of a sequence) are stepped into, fragments of encapsulated
        // pixel data and every other value are stepped over.
        if item && e == 0xE000 && !in_encapsulated {
            if header.len as u64 > left {
                return bad(format!("an item claims {} bytes but {left} remain", header.len));
            }
            continue;
        }
        if sequence {
            if header.len as u64 > left {
                return bad(format!("sequence ({g:04X},{e:04X}) claims {} bytes but {left} remain", header.len));
            }
            continue;
        }
        if header.len as u64 > left {
            return bad(format!("element ({g:04X},{e:04X}) claims {} bytes but {left} remain", header.len));
        }
        pos += header.len as u64;
        r.seek(SeekFrom::Start(pos)).map_err(|e| LoadError::io(path, e))?;
        if header.tag == PIXEL_DATA {
            pixel_data_done = true;
        }
    }
}
