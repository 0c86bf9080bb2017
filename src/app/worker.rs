//! The render thread: owns the renderer the backend setting chooses (the
//! GPU, or the CPU renderer on a software rasteriser or without an
//! adapter, or after the GPU failed), draws 3D frames and MPR slices off
//! the UI thread, and keeps only the newest request of each kind, so a
//! drag never queues stale work.

use crate::frame::{FrameParams, FramePlan};
use crate::mpr::{ResliceRequest, SliceValues, reslice};
use crate::reference::Prepared;
use crate::render::{BackendChoice, Chosen, RenderError, Renderer};
use crate::transfer::TransferFunction;
use crate::volume::Volume;
use std::sync::Arc;
use std::sync::mpsc::{Receiver, Sender, TryRecvError, channel};
use std::time::Instant;

pub enum Job {
    Volume(Arc<Volume>),
    Transfer(TransferFunction),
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
    /// Starts the thread on `backend`; `wake` is called after each result
    /// (the UI's repaint).
    pub fn spawn(backend: BackendChoice, wake: impl Fn() + Send + 'static) -> Worker {
        let (jobs, rx) = channel();
        let (tx, done) = channel();
        let thread = std::thread::Builder::new()
            .name("penumbra-render".into())
            .spawn(move || run(backend, rx, tx, wake))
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

fn run(choice: BackendChoice, jobs: Receiver<Job>, done: Sender<Done>, wake: impl Fn()) {
    let chosen = crate::render::choose(choice);
    let _ = done.send(Done::Adapter(chosen.describe()));
    let mut backend = match chosen {
        Chosen::Gpu(ctx) => Backend::Gpu(Box::new(Renderer::new(*ctx))),
        Chosen::Cpu { .. } => Backend::Cpu,
    };
    wake();
    let mut volume: Option<Arc<Volume>> = None;
    // What the CPU renderer keeps of the volume, made at its first frame.
    let mut prepared: Option<Prepared> = None;
    let mut transfer: Option<TransferFunction> = None;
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
        let mut frame = None;
        let mut slices: [Option<(ResliceRequest, u64)>; 3] = Default::default();
        let mut exports = Vec::new();
        for job in batch {
            match job {
                Job::Volume(v) => {
                    if let Backend::Gpu(r) = &mut backend {
                        match crate::render::contained(|| r.set_volume(&v)) {
                            Ok(warnings) => {
                                warnings.into_iter().for_each(|w| {
                                    let _ = done.send(Done::Error(format!("warning: {w}")));
                                });
                                if let Some(tf) = &transfer {
                                    r.set_transfer_function(tf, v.value_range());
                                }
                                if crate::render::simulate_gpu_loss() {
                                    r.lose_device();
                                }
                            }
                            // The CPU reference draws what the GPU could not hold or lost.
                            Err(e) => fall_back(&mut backend, &done, &e),
                        }
                    }
                    volume = Some(v);
                    prepared = None;
                    frame = None;
                    slices = Default::default();
                }
                Job::Transfer(tf) => {
                    if let (Backend::Gpu(r), Some(v)) = (&mut backend, &volume) {
                        r.set_transfer_function(&tf, v.value_range());
                    }
                    transfer = Some(tf);
                }
                Job::Frame { params, tag } => frame = Some((params, tag)),
                Job::Slice { view, request, tag } => {
                    if let Some(slot) = slices.get_mut(view) {
                        *slot = Some((request, tag));
                    }
                }
                Job::ExportFrame { params, path } => exports.push((params, path)),
            }
        }
        let Some(v) = &volume else { continue };
        for (view, slot) in slices.into_iter().enumerate() {
            if let Some((request, tag)) = slot {
                let values = reslice(v, &request);
                let _ = done.send(Done::Slice { view, values, tag });
                wake();
            }
        }
        let tf = transfer.clone().unwrap_or_else(|| TransferFunction::default_for(v.modality(), v.value_range()));
        if let Some((params, tag)) = frame {
            let start = Instant::now();
            let image = draw_or_fall_back(&mut backend, &done, v, &mut prepared, &tf, &params);
            let ms = start.elapsed().as_secs_f64() * 1000.0;
            let _ = done.send(Done::Frame { image, ms, tag });
            wake();
        }
        for (params, path) in exports {
            let image = draw_or_fall_back(&mut backend, &done, v, &mut prepared, &tf, &params);
            let result = crate::io::write_atomically(&path, false, |out| {
                image.write_to(out, image::ImageFormat::Png).map_err(std::io::Error::other)
            })
            .map_err(|e| format!("{}: {e}", path.display()));
            let _ = done.send(match result {
                Ok(()) => Done::Exported(path),
                Err(e) => Done::Error(e),
            });
            wake();
        }
    }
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
        match crate::render::contained(|| r.render(params)) {
            Ok(frame) => return frame.image,
            Err(e) => fall_back(backend, done, &e),
        }
    }
    let prepared = prepared.get_or_insert_with(|| Prepared::of(v));
    crate::reference::render_prepared(v, prepared, tf, &FramePlan::for_volume(v, params))
}
