//! The render thread: owns the renderer the backend setting chooses (the
//! GPU, or the CPU renderer on a software rasteriser or without an
//! adapter, or after the GPU failed), draws 3D frames and MPR slices off
//! the UI thread, and keeps only the newest request of each kind, so a
//! drag never queues stale work.

use crate::frame::{FrameParams, FramePlan};
use crate::io::omezarr::CachedStore;
use crate::mpr::{ResliceRequest, SliceValues, reslice};
use crate::reference::Prepared;
use crate::render::{BackendChoice, Chosen, RenderError, Renderer};
use crate::transfer::TransferFunction;
use crate::volume::Volume;
use std::sync::Arc;
use std::sync::mpsc::{Receiver, Sender, TryRecvError, channel};
use std::time::Instant;

pub enum Job {
    /// The volume to draw, and the store it is a coarser level of (the
    /// slices read the finest level that fits from it).
    Volume(Arc<Volume>, Option<Arc<CachedStore>>),
    Transfer(TransferFunction),
    /// The GPU memory a volume may take from now on (`None`: the adapter's limit).
    GpuMemory(Option<u64>),
    /// A 3D frame; `tag` comes back with it.
    Frame {
        params: FrameParams,
        tag: u64,
    },
    /// An MPR slice for view `view`.
    Slice {
        view: usize,
        request: ResliceRequest,
        tag: u64,
    },
    /// A 3D frame written to `path` (an export at any resolution).
    ExportFrame {
        params: FrameParams,
        path: std::path::PathBuf,
    },
}

pub enum Done {
    /// The adapter the worker draws with.
    Adapter(String),
    Frame {
        image: image::RgbaImage,
        ms: f64,
        tag: u64,
    },
    Slice {
        view: usize,
        values: SliceValues,
        tag: u64,
    },
    Exported(std::path::PathBuf),
    Error(String),
}

pub struct Worker {
    jobs: Option<Sender<Job>>,
    pub done: Receiver<Done>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Drop for Worker {
    /// Closes the queue and waits: the GPU device is released on its own
    /// thread before the process tears down the driver.
    fn drop(&mut self) {
        self.jobs = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

enum Backend {
    Gpu(Box<Renderer>),
    Cpu,
}

impl Worker {
    /// Starts the thread on `backend` (a GPU holding volumes within
    /// `gpu_memory` bytes where given); `wake` is called after each result
    /// (the UI's repaint).
    pub fn spawn(backend: BackendChoice, gpu_memory: Option<u64>, wake: impl Fn() + Send + 'static) -> Worker {
        let (jobs, rx) = channel();
        let (tx, done) = channel();
        let thread = std::thread::Builder::new()
            .name("penumbra-render".into())
            .spawn(move || run(backend, gpu_memory, rx, tx, wake))
            .expect("spawn the render thread");
        Worker { jobs: Some(jobs), done, thread: Some(thread) }
    }

    pub fn send(&self, job: Job) {
        if let Some(jobs) = &self.jobs {
            // The thread only ends when this sender is dropped.
            let _ = jobs.send(job);
        }
    }
}

fn run(choice: BackendChoice, gpu_memory: Option<u64>, jobs: Receiver<Job>, done: Sender<Done>, wake: impl Fn()) {
    let chosen = crate::render::choose(choice);
    let _ = done.send(Done::Adapter(chosen.describe()));
    let backend = match chosen {
        Chosen::Gpu(ctx) => {
            let mut renderer = Renderer::new(*ctx);
            renderer.set_volume_budget(gpu_memory);
            Backend::Gpu(Box::new(renderer))
        }
        Chosen::Cpu { .. } => Backend::Cpu,
    };
    wake();
    let mut thread = RenderThread { backend, done, volume: None, finer: None, prepared: None, transfer: None };
    while let Ok(first) = jobs.recv() {
        // Take everything queued; keep the newest frame and slice per view.
        let mut batch = vec![first];
        loop {
            match jobs.try_recv() {
                Ok(job) => batch.push(job),
                Err(TryRecvError::Empty) => break,
                Err(TryRecvError::Disconnected) => return,
            }
        }
        let work = thread.take(batch);
        thread.draw(work, &wake);
    }
}

/// What the render thread holds between jobs.
struct RenderThread {
    backend: Backend,
    done: Sender<Done>,
    volume: Option<Arc<Volume>>,
    /// The store `volume` is a coarser level of.
    finer: Option<Arc<CachedStore>>,
    /// What the CPU renderer keeps of the volume, made at its first frame.
    prepared: Option<Prepared>,
    transfer: Option<TransferFunction>,
}

/// The drawing a batch of jobs asks for: the newest frame, the newest
/// slice of each view, every export.
#[derive(Default)]
struct Work {
    frame: Option<(FrameParams, u64)>,
    slices: [Option<(ResliceRequest, u64)>; 3],
    exports: Vec<(FrameParams, std::path::PathBuf)>,
}

impl RenderThread {
    /// Takes in a batch: the volume and transfer function at once, the
    /// drawing as the newest request of each kind (a new volume drops what
    /// was asked of the old one).
    fn take(&mut self, batch: Vec<Job>) -> Work {
        let mut work = Work::default();
        // A new budget: the volume uploaded again once, after the batch.
        let mut upload_again = false;
        for job in batch {
            match job {
                Job::Volume(v, finer) => {
                    self.set_volume(&v);
                    self.volume = Some(v);
                    self.finer = finer;
                    self.prepared = None;
                    work = Work { exports: work.exports, ..Work::default() };
                }
                Job::Transfer(tf) => {
                    // Bricks chosen for another transfer function stream in before the next frame.
                    if let (Backend::Gpu(r), Some(v)) = (&mut self.backend, &self.volume) {
                        r.set_transfer_function(&tf, v.value_range());
                    }
                    self.transfer = Some(tf);
                }
                Job::GpuMemory(bytes) => {
                    if let Backend::Gpu(r) = &mut self.backend {
                        r.set_volume_budget(bytes);
                        upload_again = true;
                    }
                }
                Job::Frame { params, tag } => work.frame = Some((params, tag)),
                Job::Slice { view, request, tag } => {
                    if let Some(slot) = work.slices.get_mut(view) {
                        *slot = Some((request, tag));
                    }
                }
                Job::ExportFrame { params, path } => work.exports.push((params, path)),
            }
        }
        if let (true, Some(v)) = (upload_again, self.volume.clone()) {
            self.set_volume(&v);
        }
        work
    }

    /// Uploads `v` to the GPU (its warnings to the user); the CPU renderer
    /// takes over if the GPU cannot hold it.
    fn set_volume(&mut self, v: &Volume) {
        let Backend::Gpu(r) = &mut self.backend else { return };
        match crate::render::contained(|| r.set_volume(v)) {
            Ok(warnings) => {
                for w in warnings {
                    let _ = self.done.send(Done::Error(format!("warning: {w}")));
                }
                if let Some(tf) = &self.transfer {
                    r.set_transfer_function(tf, v.value_range());
                }
                if crate::render::simulate_gpu_loss() {
                    r.lose_device();
                }
            }
            // The CPU reference draws what the GPU could not hold or lost.
            Err(e) => fall_back(&mut self.backend, &self.done, &e),
        }
    }

    /// An MPR slice where it is drawn faster (`penumbra bench`, "MPR"): on
    /// a hardware GPU; on a software one only a slab (lavapipe: a plain
    /// slice 11 ms against the CPU's 5, a 10 mm MIP slab 120–132 against
    /// 182–187) — and only from a GPU copy that holds every voxel exactly
    /// (a downsampled copy is for the 3D view, never for the slices); on
    /// the CPU when the GPU fails, as a frame would be.
    fn reslice(&mut self, v: &Volume, request: &ResliceRequest) -> SliceValues {
        if let Some(finer) = &self.finer
            && let Some(result) = finer_slice(finer, v, request)
        {
            match result {
                Ok(values) => return values,
                Err(e) => {
                    let _ = self.done.send(Done::Error(format!("{e}: the slices show the level loaded")));
                    self.finer = None;
                }
            }
        }
        if let Backend::Gpu(r) = &mut self.backend
            && r.holds_volume_exactly()
            && (request.slab.is_some() || !r.context().is_software())
        {
            match crate::render::contained(|| r.reslice(request)) {
                Ok(values) => return values,
                Err(e) => fall_back(&mut self.backend, &self.done, &e),
            }
        }
        reslice(v, request)
    }

    /// Slices first (they are quick), then the frame, then the exports.
    fn draw(&mut self, work: Work, wake: &impl Fn()) {
        let Some(v) = self.volume.clone() else { return };
        for (view, slot) in work.slices.into_iter().enumerate() {
            if let Some((request, tag)) = slot {
                let values = self.reslice(&v, &request);
                let _ = self.done.send(Done::Slice { view, values, tag });
                wake();
            }
        }
        let tf = self.transfer.clone().unwrap_or_else(|| TransferFunction::default_for(v.modality(), v.value_range()));
        if let Some((params, tag)) = work.frame {
            let start = Instant::now();
            let image = draw_or_fall_back(&mut self.backend, &self.done, &v, &mut self.prepared, &tf, &params);
            let ms = start.elapsed().as_secs_f64() * 1000.0;
            let _ = self.done.send(Done::Frame { image, ms, tag });
            wake();
        }
        for (params, path) in work.exports {
            let image = draw_or_fall_back(&mut self.backend, &self.done, &v, &mut self.prepared, &tf, &params);
            let result = crate::io::write_atomically(&path, false, |out| {
                image.write_to(out, image::ImageFormat::Png).map_err(std::io::Error::other)
            })
            .map_err(|e| format!("{}: {e}", path.display()));
            let _ = self.done.send(match result {
                Ok(()) => Done::Exported(path),
                Err(e) => Done::Error(e),
            });
            wake();
        }
    }
}

/// `request`'s slice from the finest level of `finer` that fits its cache,
/// where that is finer than `loaded`: the voxels the plane samples, read
/// in blocks the neighbouring slices share. `None` where the loaded level
/// is the best there is (the plane misses, or no finer level fits).
fn finer_slice(
    finer: &CachedStore,
    loaded: &Volume,
    request: &ResliceRequest,
) -> Option<Result<SliceValues, crate::io::LoadError>> {
    let g = &request.geometry;
    let half = request.slab.map_or(0.0, |s| s.thickness_mm / 2.0);
    let (_, level) = loaded.levels();
    let read = finer.plane(g.centre_mm, g.normal(), half, level)?;
    Some(read.map(|(part, _)| {
        // A crop box in the loaded level's indices, moved to the part's.
        let clipping = request.clipping.reindexed(loaded.world_from_index(), part.world_from_index());
        match clipping {
            Some(clipping) => reslice(&part, &ResliceRequest { clipping, ..*request }),
            None => reslice(loaded, request),
        }
    }))
}

/// Moves the session to the CPU renderer for good, and says why.
fn fall_back(backend: &mut Backend, done: &Sender<Done>, e: &RenderError) {
    *backend = Backend::Cpu;
    let why = format!("the GPU failed: {e}");
    let _ = done.send(Done::Adapter(Chosen::Cpu { why }.describe()));
}

/// Draws on the current backend; when the GPU fails (an error, or a panic
/// inside wgpu), switches to the CPU for the rest of the session, says so,
/// and draws there: the user keeps the volume, the look and the views.
fn draw_or_fall_back(
    backend: &mut Backend,
    done: &Sender<Done>,
    v: &Volume,
    prepared: &mut Option<Prepared>,
    tf: &TransferFunction,
    params: &FrameParams,
) -> image::RgbaImage {
    if let Backend::Gpu(r) = backend {
        // Bricks (over the GPU budget) for this view first: those it lacks stream in.
        let frame = crate::render::contained(|| {
            if let Some(bricks) = r.stream_bricks(v, params)? {
                let _ = done.send(Done::Error(format!("warning: {bricks}")));
            }
            r.render(params)
        });
        match frame {
            Ok(frame) => return frame.image,
            Err(e) => fall_back(backend, done, &e),
        }
    }
    let prepared = prepared.get_or_insert_with(|| Prepared::of(v));
    crate::reference::render_prepared(v, prepared, tf, &FramePlan::for_volume(v, params))
}
