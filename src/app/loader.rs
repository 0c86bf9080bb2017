//! Loading in the background: a thread per load, its progress shared with
//! the UI, its result collected by polling. Dropping a `Loading` (Cancel, or
//! opening something else) cancels it: the UI is free at once, and the
//! thread stops at its next file and frees what it had read.

use crate::io::omezarr::{CachedStore, Store};
use crate::io::{LoadError, LoadOptions, Progress, load_paths};
use crate::volume::{Histogram, Volume};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, TryRecvError, channel};
use std::sync::{Arc, Mutex};

/// What to load: paths as one input, the series among several, the time
/// point of a 4D input.
#[derive(Clone, Debug, Default)]
pub struct Request {
    pub paths: Vec<PathBuf>,
    pub series_uid: Option<String>,
    pub time_point: Option<usize>,
    /// The channel and level of a multiscale store.
    pub part: crate::io::Part,
}

/// A loaded volume with its histogram, computed on the loader's thread so
/// that showing it (a 4D volume's next time point, say) costs the UI nothing.
pub struct Loaded {
    pub volume: Volume,
    pub histogram: Histogram,
    /// The store a coarser level was loaded from, where the finest did not
    /// fit: the slice views read their planes from its finer levels.
    pub finer: Option<Arc<CachedStore>>,
}

impl Loaded {
    /// Bins of the transfer-function editor's histogram.
    const BINS: usize = 256;

    pub fn new(volume: Volume) -> Loaded {
        let histogram = volume.histogram(Loaded::BINS);
        Loaded { volume, histogram, finer: None }
    }
}

/// The least the slice views' block cache may hold: a 1024² plane's blocks
/// of 64 slices of 16-bit voxels take 128 MiB, a 512² plane's 32 MiB.
const FINER_CACHE_FLOOR: u64 = 64 << 20;

/// The store behind `volume` when it is a level coarser than the finest,
/// chosen because the finest did not fit (not asked for with a level),
/// opened for cached reads within a quarter of the memory ceiling (at
/// least [`FINER_CACHE_FLOOR`]).
fn finer_source(paths: &[PathBuf], options: &LoadOptions, volume: &Volume) -> Option<Arc<CachedStore>> {
    let ([path], (_, 1..)) = (paths, volume.levels()) else { return None };
    let location = crate::io::store_location(path).filter(|_| options.part.level.is_none())?;
    let store = Store::open(&location, options).ok()?;
    let capacity = (crate::io::memory_limit(options).0 / 4).max(FINER_CACHE_FLOOR);
    Some(Arc::new(CachedStore::new(store, options, capacity)))
}

pub struct Loading {
    pub paths: Vec<PathBuf>,
    pub series_uid: Option<String>,
    pub progress: Arc<Mutex<Option<Progress>>>,
    result: Receiver<Result<Loaded, LoadError>>,
    cancel: Arc<AtomicBool>,
}

impl Drop for Loading {
    fn drop(&mut self) {
        self.cancel.store(true, Ordering::Relaxed);
    }
}

impl Loading {
    pub fn start(
        request: Request,
        max_bytes: Option<u64>,
        network: crate::io::dicomweb::NetworkOptions,
        wake: impl Fn() + Send + Sync + 'static,
    ) -> Loading {
        let progress = Arc::new(Mutex::new(None));
        let (tx, result) = channel();
        let shared = progress.clone();
        let wake = Arc::new(wake);
        let wake_on_progress = wake.clone();
        let cancel = Arc::new(AtomicBool::new(false));
        let Request { paths, series_uid, time_point, part } = request;
        let options = LoadOptions {
            series_uid: series_uid.clone(),
            time_point,
            part,
            max_bytes,
            network,
            cancel: Some(cancel.clone()),
            progress: Some(Arc::new(move |p: Progress| {
                *shared.lock().unwrap_or_else(|e| e.into_inner()) = Some(p);
                wake_on_progress();
            })),
            ..Default::default()
        };
        let to_load = paths.clone();
        std::thread::Builder::new()
            .name("penumbra-load".into())
            .spawn(move || {
                let loaded = load_paths(&to_load, &options).map(|volume| {
                    let finer = finer_source(&to_load, &options, &volume);
                    Loaded { finer, ..Loaded::new(volume) }
                });
                let _ = tx.send(loaded);
                wake();
            })
            .expect("spawn a loader thread");
        Loading { paths, series_uid, progress, result, cancel }
    }

    /// The result once the load has finished.
    pub fn poll(&self) -> Option<Result<Loaded, LoadError>> {
        match self.result.try_recv() {
            Ok(r) => Some(r),
            Err(TryRecvError::Empty) => None,
            Err(TryRecvError::Disconnected) => Some(Err(LoadError::invalid(
                self.paths.first().map_or(std::path::Path::new("."), |p| p.as_path()),
                "the loader stopped unexpectedly",
            ))),
        }
    }

    /// Done / total of the current stage, and its name.
    pub fn fraction(&self) -> Option<(f32, &'static str)> {
        let p = (*self.progress.lock().unwrap_or_else(|e| e.into_inner()))?;
        (p.total > 0).then(|| (p.done as f32 / p.total as f32, p.stage))
    }
}
