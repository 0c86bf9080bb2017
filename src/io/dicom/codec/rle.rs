//! RLE Lossless (PS3.5 Annex G): a 64-byte header of up to 15 segment
//! offsets, then one PackBits segment per byte of each sample, most
//! significant byte first; colour samples form one plane each.

use super::{FrameShape, samples_to_bytes};

/// Decodes one frame into `bits_allocated`-bit native-order samples, planes
/// one after the other.
pub fn decode(frame: &[u8], shape: FrameShape) -> Result<Vec<u8>, String> {
    let bytes_per_sample = shape.pixel.bits_allocated as usize / 8;
    let planes = shape.pixel.samples_per_pixel as usize;
    let wanted = bytes_per_sample * planes;
    if frame.len() < 64 {
        return Err(format!("the RLE header needs 64 bytes, the frame has {}", frame.len()));
    }
    let word = |i: usize| u32::from_le_bytes([frame[4 * i], frame[4 * i + 1], frame[4 * i + 2], frame[4 * i + 3]]);
    let count = word(0) as usize;
    if count != wanted {
        return Err(format!(
            "the RLE header lists {count} segments; {planes} sample(s) of {} bits need {wanted}",
            shape.pixel.bits_allocated
        ));
    }
    let offsets: Vec<usize> = (1..=count).map(|i| word(i) as usize).collect();
    let pixels = shape.pixels();
    // segments[s] holds byte (s % bytes_per_sample) of plane s / bytes_per_sample.
    let mut values = vec![0u32; pixels * planes];
    for (s, &start) in offsets.iter().enumerate() {
        let end = offsets.get(s + 1).copied().unwrap_or(frame.len());
        if start < 64 || end < start || end > frame.len() {
            return Err(format!("RLE segment {} lies at bytes {start}..{end} of a {}-byte frame", s + 1, frame.len()));
        }
        let segment = unpack(&frame[start..end], pixels).map_err(|e| format!("RLE segment {}: {e}", s + 1))?;
        let (plane, byte) = (s / bytes_per_sample, s % bytes_per_sample);
        let shift = 8 * (bytes_per_sample - 1 - byte);
        for (v, b) in values[plane * pixels..(plane + 1) * pixels].iter_mut().zip(segment) {
            *v |= (b as u32) << shift;
        }
    }
    Ok(samples_to_bytes(values.into_iter(), shape.pixel.bits_allocated, pixels * planes))
}

/// PackBits (G.3.1): n ≥ 0 copies the next n + 1 bytes, −127 ≤ n ≤ −1
/// repeats the next byte 1 − n times, −128 does nothing. A segment must
/// yield `len` bytes; extra output (an encoder's padding) is dropped.
fn unpack(segment: &[u8], len: usize) -> Result<Vec<u8>, String> {
    let mut out = Vec::with_capacity(len);
    let mut i = 0;
    while out.len() < len && i < segment.len() {
        let n = segment[i] as i8;
        i += 1;
        match n {
            0..=127 => {
                let run = n as usize + 1;
                let literal = segment.get(i..i + run).ok_or("a literal run goes past the segment's end")?;
                out.extend_from_slice(literal);
                i += run;
            }
            -127..=-1 => {
                let &b = segment.get(i).ok_or("a repeat run goes past the segment's end")?;
                out.extend(std::iter::repeat_n(b, (1 - n as isize) as usize));
                i += 1;
            }
            -128 => {}
        }
    }
    if out.len() < len {
        return Err(format!("it decodes to {} bytes, {len} expected", out.len()));
    }
    out.truncate(len);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::super::series_format;
    use super::*;

    /// The encoder the tests need: literal runs only, in 128-byte chunks.
    fn pack(bytes: &[u8]) -> Vec<u8> {
        bytes.chunks(128).flat_map(|c| std::iter::once((c.len() - 1) as u8).chain(c.iter().copied())).collect()
    }

    fn frame(segments: &[Vec<u8>]) -> Vec<u8> {
        let mut header = vec![0u8; 64];
        header[..4].copy_from_slice(&(segments.len() as u32).to_le_bytes());
        let mut offset = 64u32;
        let mut body = Vec::new();
        for (i, s) in segments.iter().enumerate() {
            header[4 + 4 * i..8 + 4 * i].copy_from_slice(&offset.to_le_bytes());
            offset += s.len() as u32;
            body.extend_from_slice(s);
        }
        header.extend(body);
        header
    }

    #[test]
    fn thirty_two_bit_samples_come_from_four_segments() {
        let values = [0x0102_0304u32, 0xFFFF_FFFE, 7];
        let segments: Vec<Vec<u8>> = (0..4).map(|b| pack(&values.map(|v| (v >> (24 - 8 * b)) as u8))).collect();
        let shape = FrameShape { rows: 1, columns: 3, pixel: series_format(32, 1) };
        let bytes = decode(&frame(&segments), shape).unwrap();
        let decoded: Vec<u32> = bytes.chunks(4).map(|c| u32::from_ne_bytes(c.try_into().unwrap())).collect();
        assert_eq!(decoded, values);
    }

    #[test]
    fn repeat_runs_and_padding() {
        // −2 repeats 3 times; 0 copies one byte; the trailing byte is padding.
        let shape = FrameShape { rows: 2, columns: 2, pixel: series_format(8, 1) };
        assert_eq!(decode(&frame(&[vec![0xFE, 9, 0x00, 4, 0x00]]), shape).unwrap(), vec![9, 9, 9, 4]);
    }

    #[test]
    fn broken_frames_are_errors() {
        let shape = FrameShape { rows: 2, columns: 2, pixel: series_format(16, 1) };
        assert!(decode(&[0; 10], shape).unwrap_err().contains("64 bytes"));
        let one = frame(&[pack(&[1, 2, 3, 4])]);
        assert!(decode(&one, shape).unwrap_err().contains("lists 1 segments"));
        let short = frame(&[pack(&[1, 2, 3]), pack(&[1, 2, 3, 4])]);
        assert!(decode(&short, shape).unwrap_err().contains("segment 1: it decodes to 3 bytes"));
        let mut cut = frame(&[pack(&[1, 2, 3, 4]), pack(&[1, 2, 3, 4])]);
        cut.truncate(cut.len() - 2);
        assert!(decode(&cut, shape).unwrap_err().contains("segment 2"));
        let mut wild = frame(&[pack(&[1, 2, 3, 4]), pack(&[1, 2, 3, 4])]);
        wild[8..12].copy_from_slice(&9999u32.to_le_bytes());
        assert!(decode(&wild, shape).unwrap_err().contains("segment 1 lies at bytes 64..9999"));
    }
}
