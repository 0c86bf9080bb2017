//! Refusing volumes that cannot fit, before allocating them.

use super::{LoadError, LoadOptions};
use crate::volume::VoxelType;
use std::path::Path;

/// Fraction of the currently available memory a single volume may take by default.
const DEFAULT_MEMORY_FRACTION: f64 = 0.75;
/// Used where available memory cannot be read (non-Linux hosts).
const FALLBACK_LIMIT_BYTES: u64 = 8 << 30;

/// Names a ceiling for every load of the process (CLI and viewer alike)
/// where `LoadOptions::max_bytes` does not: a size such as `6GiB`.
pub const MAX_MEMORY_VAR: &str = "PENUMBRA_MAX_MEMORY";

/// The most bytes a decoded volume may occupy, and where that figure comes
/// from: the options, else `PENUMBRA_MAX_MEMORY`, else a share of the
/// memory available now.
pub fn memory_limit(options: &LoadOptions) -> (u64, String) {
    if let Some(limit) = options.max_bytes {
        return (limit, "the configured limit".to_string());
    }
    let from_env = std::env::var(MAX_MEMORY_VAR).ok().map(|v| (parse_bytes(&v), v));
    if let Some((Ok(limit), text)) = &from_env {
        return (*limit, format!("{MAX_MEMORY_VAR}={text}"));
    }
    let ignored = match &from_env {
        Some((Err(why), _)) => format!("; {MAX_MEMORY_VAR} ignored: {why}"),
        _ => String::new(),
    };
    match available_memory_bytes() {
        Some(available) => (
            (available as f64 * DEFAULT_MEMORY_FRACTION) as u64,
            format!(
                "{:.0}% of the {} of memory available{ignored}",
                DEFAULT_MEMORY_FRACTION * 100.0,
                super::human_bytes(available)
            ),
        ),
        None => (FALLBACK_LIMIT_BYTES, format!("the default limit; available memory is unknown{ignored}")),
    }
}

/// A size in bytes: `1000000`, `512M`, `512MiB`, `1.5G`, `6GiB`, `2TB`.
/// K, M, G, T and KiB … TiB are powers of 1024; KB … TB powers of 1000.
pub fn parse_bytes(text: &str) -> Result<u64, String> {
    let t = text.trim();
    let split = t.find(|c: char| !(c.is_ascii_digit() || c == '.')).unwrap_or(t.len());
    let (number, unit) = t.split_at(split);
    let bad = || format!("'{text}' is not a size (give e.g. 4GiB, 512MiB or a byte count)");
    let value: f64 = number.parse().map_err(|_| bad())?;
    let scale = match unit.trim().to_ascii_lowercase().as_str() {
        "" | "b" => 1.0,
        "k" | "kib" => 1024f64,
        "m" | "mib" => 1024f64.powi(2),
        "g" | "gib" => 1024f64.powi(3),
        "t" | "tib" => 1024f64.powi(4),
        "kb" => 1e3,
        "mb" => 1e6,
        "gb" => 1e9,
        "tb" => 1e12,
        _ => return Err(bad()),
    };
    let bytes = value * scale;
    // 2⁶⁴ itself rounds to u64::MAX as f64: refused with everything above it.
    if !bytes.is_finite() || bytes < 1.0 || bytes >= 2f64.powi(64) {
        return Err(bad());
    }
    Ok(bytes as u64)
}

/// The time point `wanted` asks for (by default the first), refused when
/// the input at `path` (`holder`: "file", "series") holds only `count`.
pub(crate) fn time_point(path: &Path, wanted: Option<usize>, count: usize, holder: &str) -> Result<usize, LoadError> {
    match wanted.unwrap_or(0) {
        t if t < count => Ok(t),
        t => Err(LoadError::invalid(
            path,
            format!("time point {t} does not exist: the {holder} holds {count} (0–{})", count.saturating_sub(1)),
        )),
    }
}

/// `MemAvailable` from /proc/meminfo.
pub fn available_memory_bytes() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

/// Header sizes (read as numbers) as up to three whole dims, `1` for
/// missing axes; `what` names the header field in the error.
pub fn whole_dims(path: &Path, sizes: &[f64], what: &str) -> Result<[u64; 3], LoadError> {
    if sizes.is_empty() || sizes.len() > 3 || sizes.iter().any(|s| s.fract() != 0.0 || *s < 1.0 || *s > u32::MAX as f64)
    {
        return Err(LoadError::invalid(
            path,
            format!("{what} {sizes:?} is not a list of up to three positive integers"),
        ));
    }
    let mut dims = [1u64; 3];
    for (d, s) in dims.iter_mut().zip(sizes) {
        *d = *s as u64;
    }
    Ok(dims)
}

/// Checks header dims: nonzero, product without overflow, bytes within the
/// memory limit. Returns the dims as `usize` and the voxel count.
pub fn check_dims(
    path: &Path,
    dims: [u64; 3],
    voxel_type: VoxelType,
    options: &LoadOptions,
) -> Result<([usize; 3], usize), LoadError> {
    if dims.contains(&0) {
        return Err(LoadError::invalid(path, format!("dims {dims:?} contain a zero")));
    }
    let bytes = dims[0]
        .checked_mul(dims[1])
        .and_then(|n| n.checked_mul(dims[2]))
        .and_then(|n| n.checked_mul(voxel_type.size_bytes() as u64));
    let Some(bytes) = bytes else {
        return Err(LoadError::invalid(path, format!("dims {dims:?} of {voxel_type} overflow a 64-bit byte count")));
    };
    let (limit, limit_source) = memory_limit(options);
    if bytes > limit || usize::try_from(bytes).is_err() {
        return Err(LoadError::TooLarge {
            path: path.to_path_buf(),
            dims,
            bytes_per_voxel: voxel_type.size_bytes(),
            bytes,
            limit,
            limit_source,
        });
    }
    let dims = dims.map(|d| d as usize);
    Ok((dims, dims[0] * dims[1] * dims[2]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refuses_zero_overflow_and_too_large() {
        let p = Path::new("v.raw");
        let opts = LoadOptions { max_bytes: Some(1 << 20), ..Default::default() };
        assert!(check_dims(p, [0, 1, 1], VoxelType::U8, &opts).is_err());
        let e = check_dims(p, [u64::MAX, 2, 1], VoxelType::U8, &opts).unwrap_err();
        assert!(e.to_string().contains("overflow"), "{e}");
        let e = check_dims(p, [1024, 1024, 1], VoxelType::I16, &opts).unwrap_err();
        assert!(matches!(e, LoadError::TooLarge { bytes: 2097152, .. }), "{e}");
        let (dims, n) = check_dims(p, [512, 512, 2], VoxelType::U16, &opts).unwrap();
        assert_eq!((dims, n), ([512, 512, 2], 524288));
    }

    #[test]
    fn sizes_parse_in_binary_and_decimal_units() {
        assert_eq!(parse_bytes("1000000"), Ok(1_000_000));
        assert_eq!(parse_bytes("512M"), Ok(512 << 20));
        assert_eq!(parse_bytes("6GiB"), Ok(6 << 30));
        assert_eq!(parse_bytes(" 1.5 gib "), Ok(3 << 29));
        assert_eq!(parse_bytes("2TB"), Ok(2_000_000_000_000));
        for bad in ["", "GiB", "-1G", "1.2.3G", "4 apples", "0", "1e30T", "16777216T", "18446744073709551616"] {
            let e = parse_bytes(bad).unwrap_err();
            assert!(e.contains(&format!("'{bad}'")), "{bad}: {e}");
        }
    }

    #[test]
    fn default_limit_comes_from_available_memory() {
        let (limit, source) = memory_limit(&LoadOptions::default());
        assert!(limit > 0);
        assert!(!source.is_empty());
    }
}
