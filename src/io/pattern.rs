//! Numbered data-file names (`slice%03d.raw 1 120 1`), as NRRD's `data file`
//! and MetaImage's `ElementDataFile` give them.

/// The most files one pattern may name.
const MAX_FILES: i128 = 1 << 20;
/// The widest `%0Nd` field accepted (an i64 has at most 20 characters).
const MAX_WIDTH: usize = 20;

/// The names `pattern` (with one printf-style `%d` or `%0Nd`) gives for
/// `min`, `min + step`, … up to `max` inclusive; `step` may be negative.
pub fn numbered_names(pattern: &str, min: i64, max: i64, step: i64) -> Result<Vec<String>, String> {
    let (prefix, rest) = pattern.split_once('%').ok_or_else(|| format!("pattern '{pattern}' has no %d"))?;
    let (spec, suffix) = rest.split_once('d').ok_or_else(|| format!("pattern '{pattern}' has no %d"))?;
    if !spec.bytes().all(|b| b.is_ascii_digit()) {
        return Err(format!("pattern '{pattern}': only %d and %0Nd are understood"));
    }
    let zero_padded = spec.starts_with('0');
    let width: usize = match spec.trim_start_matches('0') {
        "" => 0,
        digits => digits.parse().unwrap_or(usize::MAX),
    };
    if width > MAX_WIDTH {
        return Err(format!("pattern '{pattern}': a field width of {spec} is not usable"));
    }
    let span = max as i128 - min as i128;
    if step == 0 || span.signum() * (step as i128).signum() < 0 || span / step as i128 >= MAX_FILES {
        return Err(format!("the range {min} {max} {step} is not usable"));
    }
    let count = span / step as i128 + 1;
    Ok((0..count)
        .map(|k| {
            let i = min as i128 + k * step as i128;
            let number = if zero_padded { format!("{i:0width$}") } else { format!("{i:width$}") };
            format!("{prefix}{number}{suffix}")
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::numbered_names;

    #[test]
    fn names_follow_the_pattern_in_either_direction() {
        assert_eq!(numbered_names("s%03d.raw", 1, 3, 1).unwrap(), ["s001.raw", "s002.raw", "s003.raw"]);
        assert_eq!(numbered_names("q.%d", 7, 3, -2).unwrap(), ["q.7", "q.5", "q.3"]);
        assert_eq!(numbered_names("%d", 5, 5, 1).unwrap(), ["5"]);
        assert_eq!(numbered_names("x%2d", 9, 10, 1).unwrap(), ["x 9", "x10"]);
    }

    #[test]
    fn unusable_patterns_and_ranges_are_errors_not_panics() {
        for (pattern, min, max, step) in [
            ("s%0684944843d", 0, 7, 1), // found by the nrrd fuzz target: the width panicked in format!
            ("s%99999999999999999999999d", 0, 1, 1),
            ("s%xd", 0, 1, 1),
            ("nopercent", 0, 1, 1),
            ("s%d", 0, 7, 0),
            ("s%d", 0, 7, -1),
            ("s%d", i64::MIN, i64::MAX, 1),
            ("s%d", i64::MAX - 1, i64::MAX, i64::MAX),
        ] {
            let result = numbered_names(pattern, min, max, step);
            if pattern == "s%d" && min == i64::MAX - 1 {
                assert_eq!(result.unwrap(), [format!("s{}", i64::MAX - 1)], "no overflow past max");
            } else {
                assert!(result.is_err(), "{pattern} {min} {max} {step}: {result:?}");
            }
        }
    }
}
