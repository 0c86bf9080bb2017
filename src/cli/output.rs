//! The arguments `render`, `slice` and `movie` share: which renderer draws, and the
//! PNG it goes to (never replacing a file without `--force`).

use anyhow::{Context, Result, bail};
use clap::Args;
use penumbra::render::BackendChoice;
use std::path::PathBuf;

#[derive(Args)]
pub struct ImageOutput {
    /// auto (a hardware GPU, else the CPU renderer: faster than a software
    /// rasteriser), gpu (any GPU adapter, Mesa's lavapipe included) or cpu.
    /// The CPU finishes the job if the GPU fails.
    #[arg(long, default_value_t = BackendChoice::Auto)]
    pub backend: BackendChoice,
    /// The GPU memory the volume may take (e.g. 512MiB; its texture and
    /// surface field): a larger volume is drawn from a copy downsampled by
    /// the mean that fits. Default: what the adapter allows.
    #[arg(long, value_name = "SIZE", value_parser = penumbra::io::parse_bytes)]
    pub gpu_memory: Option<u64>,
    /// Output file: a PNG (`movie`: .gif, or .png for an animated PNG).
    #[arg(short, long)]
    pub output: PathBuf,
    /// Replace an existing output file.
    #[arg(long)]
    pub force: bool,
}

impl ImageOutput {
    /// Fails before any work when the output exists and `--force` is not given.
    pub fn check_free(&self) -> Result<()> {
        if !self.force && self.output.exists() {
            bail!("{}: already exists (pass --force to overwrite)", self.output.display());
        }
        Ok(())
    }

    /// Writes `image` as PNG through a temporary file moved into place
    /// (`penumbra::io::write_atomically`).
    pub fn write(&self, image: &image::RgbaImage) -> Result<()> {
        penumbra::io::write_atomically(&self.output, self.force, |out| {
            image.write_to(out, image::ImageFormat::Png).map_err(std::io::Error::other)
        })
        .with_context(|| format!("writing {}", self.output.display()))?;
        eprintln!("wrote {}", self.output.display());
        Ok(())
    }
}
