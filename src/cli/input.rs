//! The input options shared by subcommands that load a volume.

use super::progress;
use clap::Args;
use penumbra::io::{self, Endian, LoadOptions, RawOptions};
use penumbra::volume::{Modality, Volume, VoxelType};
use std::path::PathBuf;

#[derive(Args, Clone)]
pub struct InputArgs {
    /// A DICOM folder or files, or a .nrrd/.nhdr/.mha/.mhd/.nii/.nii.gz file, an OME-Zarr
    /// store (a .zarr folder), or raw data; or a URL: a DICOMweb series
    /// (http(s)://…/studies/<uid>/series/<uid>) or an OME-Zarr store.
    pub paths: Vec<PathBuf>,
    /// With several DICOM series in the input, the one to load.
    #[arg(long, value_name = "UID")]
    pub series: Option<String>,
    /// Raw input: voxels per axis, X,Y,Z.
    #[arg(long, value_parser = parse_u64_triple, requires = "voxel_type")]
    pub dims: Option<[u64; 3]>,
    /// Raw input: voxel type (u8, i8, u16, i16, u32, i32, f32).
    #[arg(long = "type", id = "voxel_type", requires = "dims")]
    pub voxel_type: Option<VoxelType>,
    /// Raw input: voxel spacing in mm, S or X,Y,Z (default 1).
    #[arg(long, value_parser = parse_spacing)]
    pub spacing: Option<[f64; 3]>,
    /// Raw input: byte order of multi-byte voxels.
    #[arg(long, default_value = "little")]
    pub endian: Endian,
    /// Raw input: bytes to skip before the first voxel.
    #[arg(long, default_value_t = 0)]
    pub header_bytes: u64,
    /// Raw input: the modality (CT values are taken as HU).
    #[arg(long)]
    pub modality: Option<ModalityArg>,
    /// The largest decoded volume to accept (e.g. 6GiB, 512MiB); by default
    /// PENUMBRA_MAX_MEMORY, else 75 % of the memory available.
    #[arg(long, value_name = "SIZE", value_parser = io::parse_bytes)]
    pub max_memory: Option<u64>,
    /// The time point of a 4D file (0-based, in the file's own numbering;
    /// default the first). `info` says how many there are.
    #[arg(long, value_name = "T")]
    pub time_point: Option<usize>,
    /// The channel of a multi-channel image (OME-Zarr; 0-based).
    #[arg(long, value_name = "C")]
    pub channel: Option<usize>,
    /// The resolution level of a multiscale image (OME-Zarr; 0 = finest;
    /// default the finest that fits --max-memory). `info` lists them.
    #[arg(long, value_name = "L")]
    pub level: Option<usize>,
    #[command(flatten)]
    pub network: NetworkArgs,
}

/// How to reach a DICOMweb server (inputs given as URLs, `pacs search`).
#[derive(Args, Clone)]
pub struct NetworkArgs {
    /// Seconds to wait for a connection to the server.
    #[arg(long, value_name = "S", default_value_t = 10.0, value_parser = parse_seconds)]
    pub connect_timeout_s: f64,
    /// Seconds to wait for the server's answer and for each read of it.
    #[arg(long, value_name = "S", default_value_t = 60.0, value_parser = parse_seconds)]
    pub read_timeout_s: f64,
    /// Do not verify the server's TLS certificate (a self-signed server you trust).
    #[arg(long)]
    pub insecure: bool,
}

impl NetworkArgs {
    /// Credentials from the environment (PENUMBRA_DICOMWEB_USER and
    /// _PASSWORD, or _TOKEN), the user's cache.
    pub fn options(&self) -> io::dicomweb::NetworkOptions {
        io::dicomweb::NetworkOptions {
            connect_timeout: std::time::Duration::from_secs_f64(self.connect_timeout_s),
            read_timeout: std::time::Duration::from_secs_f64(self.read_timeout_s),
            insecure: self.insecure,
            ..Default::default()
        }
    }
}

/// `--time-range A..B`: time points A to B of a 4D input, both included (0-based).
pub fn parse_time_range(s: &str) -> Result<std::ops::RangeInclusive<usize>, String> {
    let bad = || format!("'{s}': give A..B, the first and last time point (0-based, B ≥ A)");
    let (a, b) = s.split_once("..").ok_or_else(bad)?;
    let (a, b): (usize, usize) = (a.trim().parse().map_err(|_| bad())?, b.trim().parse().map_err(|_| bad())?);
    if b < a {
        return Err(bad());
    }
    Ok(a..=b)
}

/// The time points of a 4D input that `range` asks for (all without one),
/// `first` (already loaded) among them where it falls in the range, the
/// others loaded; refused when the range reaches past the last or when
/// together they would pass the memory ceiling (each the size of `first`,
/// twice that when the caller makes a copy of each: `copied`).
pub fn load_time_points(
    input: &InputArgs,
    first: Volume,
    range: Option<&std::ops::RangeInclusive<usize>>,
    copied: bool,
) -> anyhow::Result<Vec<Volume>> {
    let count = first.time().count;
    let range = range.cloned().unwrap_or(0..=count - 1);
    if *range.end() >= count {
        anyhow::bail!(
            "--time-range {}..{}: the input holds {count} time points (0–{})",
            range.start(),
            range.end(),
            count - 1
        );
    }
    // A copy beside each (`copied`) is counted as large as the time point.
    let each = first.voxels().as_bytes().len() as u64 * if copied { 2 } else { 1 };
    let n = (range.end() - range.start() + 1) as u64;
    let (ceiling, source) = io::memory_limit(&input.options());
    if each.saturating_mul(n) > ceiling {
        let with_copy = if copied { " with the copy the output is written from" } else { "" };
        anyhow::bail!(
            "{n} time points of {}{with_copy} need {} together, over the {} ceiling ({source}); pass --max-memory or a --time-range",
            io::human_bytes(each),
            io::human_bytes(each.saturating_mul(n)),
            io::human_bytes(ceiling)
        );
    }
    let index = first.time().index;
    let mut first = Some(first);
    range
        .map(|t| match first.take_if(|_| t == index) {
            Some(v) => Ok(v),
            None => load_time_point(input, t),
        })
        .collect()
}

/// Time point `t` of the input.
pub fn load_time_point(input: &InputArgs, t: usize) -> anyhow::Result<Volume> {
    let mut input = input.clone();
    input.time_point = Some(t);
    input.load()
}

fn parse_seconds(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 && v <= 86_400.0 => Ok(v),
        _ => Err(format!("'{s}': give a number of seconds above 0 (at most a day)")),
    }
}

impl InputArgs {
    /// No input options: paths to be filled in.
    pub fn none() -> InputArgs {
        InputArgs {
            paths: Vec::new(),
            series: None,
            dims: None,
            voxel_type: None,
            spacing: None,
            endian: Endian::Little,
            header_bytes: 0,
            modality: None,
            max_memory: None,
            time_point: None,
            channel: None,
            level: None,
            network: NetworkArgs { connect_timeout_s: 10.0, read_timeout_s: 60.0, insecure: false },
        }
    }

    pub fn options(&self) -> LoadOptions {
        let raw = self.dims.zip(self.voxel_type).map(|(dims, voxel_type)| {
            let mut raw = RawOptions::new(dims, voxel_type);
            raw.spacing_mm = self.spacing.unwrap_or([1.0; 3]);
            raw.endian = self.endian;
            raw.header_bytes = self.header_bytes;
            raw.modality = self.modality.map_or(Modality::Other, ModalityArg::modality);
            raw
        });
        LoadOptions {
            raw,
            series_uid: self.series.clone(),
            max_bytes: self.max_memory,
            progress: progress::bar(),
            cancel: None,
            time_point: self.time_point,
            part: io::Part { channel: self.channel, level: self.level },
            network: self.network.options(),
        }
    }

    pub fn load(&self) -> anyhow::Result<Volume> {
        if self.paths.is_empty() {
            anyhow::bail!("no input given: pass a DICOM folder or files, a volume file, an OME-Zarr store, or a URL");
        }
        let options = self.options();
        let result = io::load_paths(&self.paths, &options);
        progress::finish();
        Ok(result?)
    }
}

fn parse_list<T: std::str::FromStr>(s: &str) -> Result<Vec<T>, String> {
    s.split([',', 'x', '×'])
        .map(|p| p.trim().parse::<T>().map_err(|_| format!("'{p}' is not a valid number")))
        .collect()
}

/// `N` (a cube) or `X,Y,Z`.
pub fn parse_size(s: &str) -> Result<[usize; 3], String> {
    let v: Vec<usize> = parse_list(s)?;
    let dims = match v.as_slice() {
        [n] => [*n; 3],
        [x, y, z] => [*x, *y, *z],
        _ => return Err(format!("'{s}': give N or X,Y,Z")),
    };
    if dims.iter().any(|&d| d == 0 || d > 4096) {
        return Err(format!("'{s}': each size must be in 1..=4096"));
    }
    Ok(dims)
}

fn parse_u64_triple(s: &str) -> Result<[u64; 3], String> {
    match parse_list::<u64>(s)?.as_slice() {
        [x, y, z] => Ok([*x, *y, *z]),
        _ => Err(format!("'{s}': give X,Y,Z")),
    }
}

fn parse_spacing(s: &str) -> Result<[f64; 3], String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|p| p.trim().parse::<f64>().map_err(|_| format!("'{p}' is not a number")))
        .collect::<Result<_, _>>()?;
    let spacing = match v.as_slice() {
        [d] => [*d; 3],
        [x, y, z] => [*x, *y, *z],
        _ => return Err(format!("'{s}': give S or X,Y,Z")),
    };
    if spacing.iter().any(|d| !(d.is_finite() && *d > 0.0)) {
        return Err(format!("'{s}': spacings must be positive"));
    }
    Ok(spacing)
}

/// `WIDTHxHEIGHT`, each 1..=16384.
pub fn parse_image_size(s: &str) -> Result<(u32, u32), String> {
    let parts: Vec<u32> = s
        .split(['x', ',', '×'])
        .map(|p| p.trim().parse::<u32>())
        .collect::<Result<_, _>>()
        .map_err(|_| format!("'{s}': give WIDTHxHEIGHT"))?;
    match parts.as_slice() {
        [w, h] if (1..=16384).contains(w) && (1..=16384).contains(h) => Ok((*w, *h)),
        _ => Err(format!("'{s}': give WIDTHxHEIGHT, each 1..=16384")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_and_spacings() {
        assert_eq!(parse_size("64"), Ok([64; 3]));
        assert_eq!(parse_size("512,512,88"), Ok([512, 512, 88]));
        assert_eq!(parse_size("256x256x128"), Ok([256, 256, 128]));
        assert!(parse_size("0").is_err());
        assert!(parse_size("1,2").is_err());
        assert_eq!(parse_spacing("3.2,3.2,1.5"), Ok([3.2, 3.2, 1.5]));
        assert!(parse_spacing("-1").is_err());
        assert_eq!(parse_u64_triple("64,64,93"), Ok([64, 64, 93]));
    }
}

/// `--modality` of a raw input.
#[derive(Clone, Copy, clap::ValueEnum)]
pub enum ModalityArg {
    Ct,
    Mr,
    Us,
    Other,
}

impl ModalityArg {
    fn modality(self) -> Modality {
        match self {
            ModalityArg::Ct => Modality::Ct,
            ModalityArg::Mr => Modality::Mr,
            ModalityArg::Us => Modality::Us,
            ModalityArg::Other => Modality::Other,
        }
    }
}
