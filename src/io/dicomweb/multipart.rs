//! `multipart/related` bodies (RFC 2046 § 5.1, RFC 2387) as WADO-RS sends
//! instances: a boundary from the Content-Type, parts of headers and bytes.

/// The `boundary` parameter of a multipart Content-Type (quoted or not).
pub fn boundary(content_type: &str) -> Result<String, String> {
    let mut params = content_type.split(';');
    let kind = params.next().unwrap_or("").trim().to_ascii_lowercase();
    if !kind.starts_with("multipart/") {
        return Err(format!("the answer is {}, not multipart/related", shown(content_type)));
    }
    for p in params {
        let Some((key, value)) = p.split_once('=') else { continue };
        if key.trim().eq_ignore_ascii_case("boundary") {
            let value = value.trim().trim_matches('"');
            // RFC 2046: 1 to 70 characters.
            if value.is_empty() || value.len() > 70 {
                return Err(format!("the multipart boundary '{value}' is not 1 to 70 characters"));
            }
            return Ok(value.to_string());
        }
    }
    Err(format!("the multipart answer names no boundary ({})", shown(content_type)))
}

fn shown(content_type: &str) -> String {
    if content_type.is_empty() { "without a Content-Type".to_string() } else { format!("'{content_type}'") }
}

/// One part: its Content-Type (if it gave one) and its bytes.
#[derive(Debug)]
pub struct Part<'a> {
    pub content_type: Option<String>,
    pub body: &'a [u8],
}

/// The parts of `body` between `--boundary` delimiters, up to the closing
/// `--boundary--`. A body without the closing delimiter was cut short.
pub fn parts<'a>(body: &'a [u8], boundary: &str) -> Result<Vec<Part<'a>>, String> {
    let delimiter = format!("--{boundary}");
    let delimiter = delimiter.as_bytes();
    // The first delimiter may open the body or follow a preamble's CRLF.
    let mut at = if body.starts_with(delimiter) {
        delimiter.len()
    } else {
        let first = find(body, &[b"\r\n", delimiter].concat())
            .ok_or_else(|| format!("the multipart boundary '{boundary}' from the Content-Type is not in the body"))?;
        first + 2 + delimiter.len()
    };
    let mut parts = Vec::new();
    loop {
        let rest = &body[at..];
        if rest.starts_with(b"--") {
            return Ok(parts);
        }
        // Transport padding, then the line break that ends the delimiter line.
        let line_end = find(rest, b"\r\n").ok_or_else(truncated)?;
        if rest[..line_end].iter().any(|b| !matches!(b, b' ' | b'\t')) {
            return Err(format!("the multipart boundary '{boundary}' is followed by other text"));
        }
        let part_start = at + line_end + 2;
        let next = find(&body[part_start..], &[b"\r\n", delimiter].concat()).ok_or_else(truncated)?;
        parts.push(part(&body[part_start..part_start + next])?);
        at = part_start + next + 2 + delimiter.len();
    }
}

fn truncated() -> String {
    "the multipart answer ends before its closing boundary (cut short)".to_string()
}

/// Headers up to the blank line, then the bytes.
fn part(bytes: &[u8]) -> Result<Part<'_>, String> {
    // A part without headers starts with the blank line itself.
    let (head, body) = if bytes.starts_with(b"\r\n") {
        (&bytes[..0], &bytes[2..])
    } else {
        let end = find(bytes, b"\r\n\r\n").ok_or("a multipart part has no blank line after its headers")?;
        (&bytes[..end], &bytes[end + 4..])
    };
    let head = String::from_utf8_lossy(head);
    let content_type = head.split("\r\n").find_map(|line| {
        let (name, value) = line.split_once(':')?;
        name.trim().eq_ignore_ascii_case("content-type").then(|| value.trim().to_string())
    });
    Ok(Part { content_type, body })
}

fn find(haystack: &[u8], needle: &[u8]) -> Option<usize> {
    haystack.windows(needle.len()).position(|w| w == needle)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn body(boundary: &str, parts: &[&[u8]], close: bool) -> Vec<u8> {
        let mut out = b"preamble to ignore\r\n".to_vec();
        for p in parts {
            out.extend(format!("--{boundary}\r\nContent-Type: application/dicom\r\n\r\n").as_bytes());
            out.extend(*p);
            out.extend(b"\r\n");
        }
        if close {
            out.extend(format!("--{boundary}--\r\n").as_bytes());
        }
        out
    }

    #[test]
    fn boundaries_quoted_or_not() {
        let ct = "multipart/related; type=\"application/dicom\"; boundary=\"a b:c\"";
        assert_eq!(boundary(ct).unwrap(), "a b:c");
        assert_eq!(boundary("Multipart/Related;boundary=xyz").unwrap(), "xyz");
        assert!(boundary("application/json").unwrap_err().contains("not multipart"));
        assert!(boundary("multipart/related; type=x").unwrap_err().contains("no boundary"));
    }

    #[test]
    fn parts_keep_their_bytes_even_with_line_breaks_inside() {
        let a: &[u8] = b"DICM\r\n--almost the boundary\r\n";
        let b: &[u8] = b"\x00\x01\x02";
        let all = body("BOUND", &[a, b], true);
        let parts = parts(&all, "BOUND").unwrap();
        assert_eq!(parts.len(), 2);
        assert_eq!(parts[0].body, a);
        assert_eq!(parts[1].body, b);
        assert_eq!(parts[0].content_type.as_deref(), Some("application/dicom"));
    }

    #[test]
    fn a_wrong_boundary_or_a_cut_body_is_an_error() {
        let all = body("BOUND", &[b"abc"], true);
        assert!(parts(&all, "OTHER").unwrap_err().contains("not in the body"));
        let cut = body("BOUND", &[b"abc", b"def"], false);
        assert!(parts(&cut, "BOUND").unwrap_err().contains("cut short"));
        let cut_in_headers = b"--BOUND\r\nContent-Type: appl".to_vec();
        assert!(parts(&cut_in_headers, "BOUND").is_err());
        assert!(parts(b"", "BOUND").is_err());
        // No parts at all, properly closed.
        assert_eq!(parts(b"--BOUND--\r\n", "BOUND").unwrap().len(), 0);
    }
}
