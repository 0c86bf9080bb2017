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

/// The VRs with a 16-bit length (PS3.5 7.1.2); every other VR, unknown ones
/// included (dicom-rs reads those as UN), has a 32-bit length.
fn short_vr(vr: [u8; 2]) -> bool {
    matches!(
        &vr,
        b"AE"
            | b"AS"
            | b"AT"
            | b"CS"
            | b"DA"
            | b"DS"
            | b"DT"
            | b"FL"
            | b"FD"
            | b"IS"
            | b"LO"
            | b"LT"
            | b"PN"
            | b"SH"
            | b"SL"
            | b"SS"
            | b"ST"
            | b"TM"
            | b"UI"
            | b"UL"
            | b"US"
    )
}

/// The size of one value of a binary VR. dicom-rs reads ⌊length / size⌋
/// values and leaves the remainder unread, so a length that is not a
/// multiple of it shifts every element after it (found by the fuzzer: a UL
/// of length 2 turned the next bytes into an element claiming 4 GB; Pixel
/// Data as OV of 142 bytes, 6 left unread, into one claiming 1.4 GB).
fn value_size(vr: [u8; 2]) -> Option<u32> {
    match &vr {
        b"US" | b"SS" | b"OW" => Some(2),
        b"UL" | b"SL" | b"FL" | b"AT" | b"OF" | b"OL" => Some(4),
        b"FD" | b"SV" | b"UV" | b"OD" | b"OV" => Some(8),
        _ => None,
    }
}

/// The dictionary's VR of a tag, as two letters (for implicit VR).
fn dictionary_vr(tag: (u16, u16)) -> Option<[u8; 2]> {
    use dicom_core::dictionary::{DataDictionary, VirtualVr};
    use dicom_object::StandardDataDictionary;
    match StandardDataDictionary.by_tag(dicom_core::Tag(tag.0, tag.1)).map(|e| e.vr) {
        Some(VirtualVr::Exact(vr)) => vr.to_string().as_bytes().try_into().ok(),
        _ => None,
    }
}

/// Whether an implicit-VR element is a sequence, by the dictionary.
fn dictionary_sequence(tag: (u16, u16)) -> bool {
    use dicom_core::dictionary::{DataDictionary, VirtualVr};
    use dicom_object::StandardDataDictionary;
    matches!(
        StandardDataDictionary.by_tag(dicom_core::Tag(tag.0, tag.1)).map(|e| e.vr),
        Some(VirtualVr::Exact(dicom_core::VR::SQ))
    )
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
    let len = if short_vr(vr) {
        let mut two = [0u8; 2];
        r.read_exact(&mut two)?;
        u16_of(two) as u32
    } else {
        r.read_exact(&mut [0u8; 2])?;
        r.read_exact(&mut four)?;
        u32_of(four)
    };
    Ok(Some(Header { tag, vr: Some(vr), len }))
}

/// Checks the file meta group's lengths alone (before it is parsed for the
/// transfer syntax the rest needs).
pub fn check_meta(path: &Path) -> Result<(), LoadError> {
    walk(path, None).map(|_| ())
}

/// Walks `path` (a file with a DICM preamble) and checks every length. A
/// deflated data set is inflated on the fly and walked the same way; it may
/// inflate to at most `max_inflated` bytes (a few hundred bytes of deflate
/// can claim gigabytes).
pub fn check(path: &Path, transfer_syntax: &str, max_inflated: u64) -> Result<Structure, LoadError> {
    if transfer_syntax == DEFLATED {
        let meta = walk(path, None)?;
        check_deflated(path, meta.valid_len, max_inflated)?;
        let size = std::fs::metadata(path).map_err(|e| LoadError::io(path, e))?.len();
        return Ok(Structure { valid_len: size, trailing: 0 });
    }
    walk(path, Some(transfer_syntax))
}

/// Deflated Explicit VR Little Endian.
pub(super) const DEFLATED: &str = "1.2.840.10008.1.2.1.99";

fn walk(path: &Path, transfer_syntax: Option<&str>) -> Result<Structure, LoadError> {
    let file = crate::io::open_source(path)?;
    let size = file.metadata().map_err(|e| LoadError::io(path, e))?.len();
    let mut r = BufReader::new(file);
    r.seek(SeekFrom::Start(132)).map_err(|e| LoadError::io(path, e))?;
    let body = match transfer_syntax {
        None => None,
        Some("1.2.840.10008.1.2") => Some(Encoding::ImplicitLe),
        Some("1.2.840.10008.1.2.2") => Some(Encoding::ExplicitBe),
        Some(_) => Some(Encoding::ExplicitLe),
    };
    walk_elements(&mut r, Walk { start: 132, size, meta: true, body }).map_err(|e| match e {
        WalkError::Io(e) => LoadError::io(path, e),
        WalkError::Corrupt(at, what) => {
            LoadError::invalid(path, format!("corrupt DICOM structure at byte {at}: {what}"))
        }
    })
}

/// Inflates the data set after the meta group (ending at `meta_end`) twice:
/// once to learn its length, then to walk it.
fn check_deflated(path: &Path, meta_end: u64, max_inflated: u64) -> Result<(), LoadError> {
    let inflater = || -> Result<_, LoadError> {
        let mut file = BufReader::new(crate::io::open_source(path)?);
        file.seek(SeekFrom::Start(meta_end)).map_err(|e| LoadError::io(path, e))?;
        Ok(BufReader::new(flate2::read::DeflateDecoder::new(file)))
    };
    let corrupt = |e: std::io::Error| LoadError::invalid(path, format!("the deflated data set is corrupt: {e}"));
    let size =
        std::io::copy(&mut inflater()?.take(max_inflated.saturating_add(1)), &mut std::io::sink()).map_err(corrupt)?;
    if size > max_inflated {
        return Err(LoadError::invalid(
            path,
            format!(
                "the deflated data set inflates to more than {} (the memory limit)",
                crate::io::human_bytes(max_inflated)
            ),
        ));
    }
    // Capped at the length measured: a file that grew meanwhile is not walked past it.
    let mut r = ForwardSeek { inner: inflater()?.take(size), pos: 0 };
    let walked = walk_elements(&mut r, Walk { start: 0, size, meta: false, body: Some(Encoding::ExplicitLe) });
    match walked {
        Ok(s) if s.trailing == 0 => Ok(()),
        Ok(s) => Err(LoadError::invalid(
            path,
            format!("{} bytes after the pixel data of the deflated data set are not DICOM", s.trailing),
        )),
        Err(WalkError::Io(e)) => Err(corrupt(e)),
        Err(WalkError::Corrupt(at, what)) => Err(LoadError::invalid(
            path,
            format!("corrupt DICOM structure at byte {at} of the inflated data set: {what}"),
        )),
    }
}

/// A stream that "seeks" forward by reading and dropping bytes: enough for
/// the walk, which only ever moves forward once past the meta group.
struct ForwardSeek<R> {
    inner: R,
    pos: u64,
}

impl<R: Read> Read for ForwardSeek<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.inner.read(buf)?;
        self.pos += n as u64;
        Ok(n)
    }
}

impl<R: Read> Seek for ForwardSeek<R> {
    fn seek(&mut self, to: SeekFrom) -> std::io::Result<u64> {
        let target = match to {
            SeekFrom::Start(p) => Some(p),
            SeekFrom::Current(d) => self.pos.checked_add_signed(d),
            SeekFrom::End(_) => None,
        };
        match target {
            Some(t) if t >= self.pos => {
                self.pos += std::io::copy(&mut (&mut self.inner).take(t - self.pos), &mut std::io::sink())?;
                Ok(self.pos)
            }
            _ => Err(std::io::Error::new(std::io::ErrorKind::Unsupported, "a forward-only stream")),
        }
    }
}

/// Where a walk starts and what it reads.
struct Walk {
    /// Offset of the first element and the stream's length.
    start: u64,
    size: u64,
    /// Whether the stream begins with the file meta group (explicit LE).
    meta: bool,
    /// The data set's encoding; `None` walks the meta group alone.
    body: Option<Encoding>,
}

enum WalkError {
    Io(std::io::Error),
    /// The offset of the element and what is wrong with it.
    Corrupt(u64, String),
}

impl From<std::io::Error> for WalkError {
    fn from(e: std::io::Error) -> Self {
        WalkError::Io(e)
    }
}

/// The end of the meta group by its group length, as dicom-object reads
/// it: whatever the groups of the elements inside, and whatever the group
/// length's own VR as long as its length is 4 (found by the fuzzer: a
/// group length as US hid a 2 GB meta element past the point where the
/// walk, wanting UL, had ended the group). `None` without a group length.
fn meta_group_end<R: Read + Seek>(r: &mut R, pos: u64) -> std::io::Result<Option<u64>> {
    let group_length = match read_header(r, Encoding::ExplicitLe) {
        Ok(Some(Header { tag: (0x0002, 0x0000), len: 4, .. })) => {
            let mut value = [0u8; 4];
            let header_end = r.stream_position()?;
            r.read_exact(&mut value).ok().map(|()| header_end + 4 + u32::from_le_bytes(value) as u64)
        }
        _ => None,
    };
    r.seek(SeekFrom::Start(pos))?;
    Ok(group_length)
}

/// Whether the element at `start` is in group 2 (peeked, explicit little
/// endian as the meta group is); `None` at the end of the stream.
fn in_meta_group<R: Read + Seek>(r: &mut R, start: u64) -> std::io::Result<Option<bool>> {
    let mut g = [0u8; 2];
    if r.read(&mut g[..1])? == 0 {
        return Ok(None);
    }
    let second = r.read_exact(&mut g[1..]);
    r.seek(SeekFrom::Start(start))?;
    Ok(Some(second.is_ok() && u16::from_le_bytes(g) == 0x0002))
}

/// An item tag (FFFE,`e`) of length `len` whose value starts at `pos`
/// with `left` bytes left in what encloses it: opens or closes an item or
/// sequence in `open`, or (inside encapsulated pixel data, `pixels` =
/// (inside, done)) steps over a fragment or ends the pixel data. Returns
/// how many bytes to step over (0 but for a fragment).
fn item_tag(
    e: u16,
    len: u32,
    (pos, left): (u64, u64),
    enc: Encoding,
    pixels: &mut (bool, bool),
    open: &mut Vec<(Option<u64>, Encoding)>,
) -> Result<u64, String> {
    let (in_encapsulated, _) = *pixels;
    let fits = |what: &str| {
        if len as u64 > left { Err(format!("{what} claims {len} bytes but {left} remain")) } else { Ok(len as u64) }
    };
    match e {
        // A fragment of encapsulated pixel data: stepped over.
        0xE000 if in_encapsulated => return fits("a pixel data fragment"),
        0xE000 if len == UNDEFINED => open.push((None, enc)),
        0xE000 => open.push((Some(pos + fits("an item")?), enc)),
        0xE0DD if in_encapsulated => *pixels = (false, true),
        0xE00D | 0xE0DD => {
            if open.last().is_some_and(|f| f.0.is_none()) {
                open.pop();
            }
        }
        _ => return Err(format!("unknown item tag (FFFE,{e:04X})")),
    }
    Ok(0)
}

/// An element other than an item tag, its value starting at `pos` with
/// `left` bytes left in what encloses it: a sequence is stepped into (its
/// items' lengths are checked too; `None`), any other value must have a
/// defined length that fits and suits its VR (`Some(len)`).
fn element_value(
    header: &Header,
    (pos, left): (u64, u64),
    enc: Encoding,
    open: &mut Vec<(Option<u64>, Encoding)>,
) -> Result<Option<u32>, String> {
    let ((g, e), len) = (header.tag, header.len);
    let fits = |what: &str| {
        if len as u64 > left { Err(format!("{what} claims {len} bytes but {left} remain")) } else { Ok(len as u64) }
    };
    let sequence = match header.vr {
        Some(vr) => &vr == b"SQ" || (&vr == b"UN" && len == UNDEFINED),
        None => len == UNDEFINED || dictionary_sequence(header.tag),
    };
    if sequence {
        // An undefined-length UN holds implicit VR.
        let inner = if header.vr == Some(*b"UN") { Encoding::ImplicitLe } else { enc };
        let end = if len == UNDEFINED { None } else { Some(pos + fits(&format!("sequence ({g:04X},{e:04X})"))?) };
        open.push((end, inner));
        return Ok(None);
    }
    if len == UNDEFINED {
        return Err(format!("element ({g:04X},{e:04X}) has an undefined length"));
    }
    fits(&format!("element ({g:04X},{e:04X})"))?;
    let vr = header.vr.or_else(|| dictionary_vr(header.tag));
    if let Some((vr, size)) = vr.and_then(|vr| value_size(vr).map(|n| (vr, n)))
        && len % size != 0
    {
        let name = String::from_utf8_lossy(&vr).into_owned();
        return Err(format!("element ({g:04X},{e:04X}) {name} has length {len}, not a multiple of {size}"));
    }
    Ok(Some(len))
}

fn walk_elements<R: Read + Seek>(r: &mut R, walk: Walk) -> Result<Structure, WalkError> {
    let Walk { start: mut pos, size, meta, body } = walk;
    let meta_only = body.is_none();
    let body = body.unwrap_or(Encoding::ExplicitLe);
    let meta_end = if meta { meta_group_end(r, pos)? } else { Some(pos) };
    let mut pixel_data_done = false;
    // Undefined-length Pixel Data: its fragments run until a sequence delimiter.
    let mut in_encapsulated = false;
    // Open sequences and items: where each ends (None: at its delimiter)
    // and how its content is encoded (an undefined-length UN holds implicit VR).
    let mut open: Vec<(Option<u64>, Encoding)> = Vec::new();
    loop {
        while open.last().is_some_and(|(end, _)| end.is_some_and(|e| pos >= e)) {
            open.pop();
        }
        let start = pos;
        let in_meta = open.is_empty()
            && match meta_end {
                Some(end) => pos < end,
                None => match in_meta_group(r, start)? {
                    Some(in_meta) => in_meta,
                    None => return Ok(Structure { valid_len: pos, trailing: 0 }),
                },
            };
        if !in_meta && open.is_empty() && meta_only {
            return Ok(Structure { valid_len: pos, trailing: 0 });
        }
        let enc = if in_meta { Encoding::ExplicitLe } else { open.last().map_or(body, |f| f.1) };
        // Junk after the pixel data is cut off, but never inside the meta
        // group's declared length: dicom-object reads all of that as meta
        // elements (found by the fuzzer: a Pixel Data inside a meta group
        // claiming 13 MB let the junk after it through, and the meta parser
        // allocated an 825 MB "transfer syntax").
        let done = pixel_data_done && open.is_empty() && !in_meta;
        let bad = |what: String| {
            if done {
                Ok(Structure { valid_len: start, trailing: size.saturating_sub(start) })
            } else {
                Err(WalkError::Corrupt(start, what))
            }
        };
        let header = match read_header(r, enc) {
            Ok(Some(h)) => h,
            Ok(None) if open.iter().all(|f| f.0.is_some()) => return Ok(Structure { valid_len: pos, trailing: 0 }),
            Ok(None) => return bad("the file ends inside a sequence".into()),
            Err(_) => return bad(format!("an element header cut short ({} bytes left)", size.saturating_sub(start))),
        };
        let header_len = r.stream_position()? - start;
        pos = start + header_len;
        // A value must fit in the nearest enclosing item or sequence of
        // defined length, not just in the file: dicom-rs steps over such a
        // container by its length (over a stray top-level item as one
        // value), so an element running past its end would put the two
        // walks out of step (found by the fuzzer: an AE of 20 564 bytes in
        // an item of 4 742 hid an 874 MB claim).
        let end = open.iter().rev().find_map(|f| f.0).unwrap_or(size).min(size);
        if pos > end {
            return bad(format!("an element header runs {} bytes past the end of its item", pos - end));
        }
        let left = end - pos;
        let (g, e) = header.tag;
        let len = header.len;
        if g == 0xFFFE {
            let mut pixels = (in_encapsulated, pixel_data_done);
            let skip = match item_tag(e, len, (pos, left), enc, &mut pixels, &mut open) {
                Ok(skip) => skip,
                Err(why) => return bad(why),
            };
            (in_encapsulated, pixel_data_done) = pixels;
            // Only a fragment is stepped over (a seek empties a BufReader).
            if skip > 0 {
                pos += skip;
                r.seek(SeekFrom::Start(pos))?;
            }
            continue;
        }
        if header.tag == PIXEL_DATA && len == UNDEFINED {
            in_encapsulated = true;
            continue;
        }
        match element_value(&header, (pos, left), enc, &mut open) {
            // A sequence, stepped into.
            Ok(None) => continue,
            Ok(Some(_)) => {}
            Err(why) => return bad(why),
        }
        pos += len as u64;
        r.seek(SeekFrom::Start(pos))?;
        if header.tag == PIXEL_DATA {
            pixel_data_done = true;
        }
    }
}
