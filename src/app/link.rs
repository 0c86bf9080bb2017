//! The link to the render thread: what was asked of it, what came back,
//! and the textures the views draw. The request protocol lives here — a
//! request carries a tag from one counter, a result is shown only when
//! nothing newer is on screen, and a view asks again only when what it
//! needs changed — so the views just say what they need.

use super::worker::{Done, Job, Worker};
use crate::frame::FrameParams;
use crate::io::omezarr::CachedStore;
use crate::mpr::{ResliceRequest, SliceGeometry, SliceValues};
use crate::render::BackendChoice;
use crate::transfer::TransferFunction;
use crate::volume::Volume;
use std::sync::Arc;

/// An MPR view's latest slice and its texture.
#[derive(Default)]
pub struct SliceView {
    pub geometry: Option<SliceGeometry>,
    pub values: Option<SliceValues>,
    pub texture: Option<egui::TextureHandle>,
    /// What the texture was coloured with.
    pub(super) texture_colouring: Option<SliceColouringKey>,
    requested: Option<(ResliceRequest, u64)>,
    shown_tag: u64,
}

/// What a slice texture's colours depend on: the window, or the transfer
/// function (by its version) when the slices show its colours.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SliceColouringKey {
    Window(crate::transfer::WindowLevel),
    Transfer(u64),
}

pub struct RenderLink {
    worker: Worker,
    /// The adapter the render thread draws with, as it describes it.
    pub adapter: String,
    /// The last request's tag; every request takes the next.
    last_tag: u64,
    /// The last 3D frame asked for, its tag, and whether it was an interactive one.
    requested_frame: Option<(FrameParams, u64, bool)>,
    /// The tag of the 3D frame on screen (later requests have larger tags).
    pub shown_frame: u64,
    pub texture_3d: Option<egui::TextureHandle>,
    pub frame_ms: Option<f64>,
    /// Measured cost of a frame in ms per megapixel: [idle, while dragging].
    pub frame_cost: [Option<f64>; 2],
    /// The fraction of the 3D view's resolution the last request used.
    pub frame_scale: f32,
    /// Which of the recent requested frames were interactive ones.
    frame_kinds: Vec<(u64, bool)>,
    pub slices: [SliceView; 3],
    /// The GPU memory a volume may take (`view --gpu-memory`).
    gpu_memory: Option<u64>,
}

impl RenderLink {
    /// A render thread on `backend` (volumes within `gpu_memory` bytes of
    /// GPU memory where given); `wake` repaints the UI after each result.
    pub fn spawn(backend: BackendChoice, gpu_memory: Option<u64>, wake: impl Fn() + Send + 'static) -> RenderLink {
        RenderLink {
            worker: Worker::spawn(backend, gpu_memory, wake),
            gpu_memory,
            adapter: "starting…".into(),
            last_tag: 0,
            requested_frame: None,
            shown_frame: 0,
            texture_3d: None,
            frame_ms: None,
            frame_cost: [None; 2],
            frame_scale: 1.0,
            frame_kinds: Vec::new(),
            slices: Default::default(),
        }
    }

    /// A new render thread on `backend`, given the study's volume (and its
    /// store) and transfer function: every view asks again, and the cost is
    /// measured afresh.
    pub fn restart(&mut self, backend: BackendChoice, wake: impl Fn() + Send + 'static, study: &super::study::Study) {
        self.worker = Worker::spawn(backend, self.gpu_memory, wake);
        self.adapter = "starting…".into();
        if let Some(volume) = &study.volume {
            self.send_volume(volume.clone(), study.finer.clone());
            self.send_transfer(study.tf.clone());
        }
        self.frame_cost = [None; 2];
        self.forget_requests();
    }

    /// The volume to draw; `finer`: the store it is a coarser level of,
    /// which the slices read instead.
    pub fn send_volume(&self, volume: Arc<Volume>, finer: Option<Arc<CachedStore>>) {
        self.worker.send(Job::Volume(volume, finer));
    }

    /// Volumes within `bytes` of GPU memory from now on (also after a
    /// restart); the 3D view asks again.
    pub fn set_gpu_memory(&mut self, bytes: Option<u64>) {
        self.gpu_memory = bytes;
        self.worker.send(Job::GpuMemory(bytes));
        self.forget_requests();
    }

    /// The transfer function changed: the 3D view asks again.
    pub fn send_transfer(&mut self, tf: TransferFunction) {
        self.worker.send(Job::Transfer(tf));
        self.requested_frame = None;
    }

    /// Every view asks again on its next repaint.
    pub fn forget_requests(&mut self) {
        self.requested_frame = None;
        for s in &mut self.slices {
            s.requested = None;
        }
    }

    /// A new volume: the slice views start empty.
    pub fn clear_slices(&mut self) {
        self.slices = Default::default();
        self.requested_frame = None;
    }

    fn next_tag(&mut self) -> u64 {
        self.last_tag += 1;
        self.last_tag
    }

    /// Asks for the 3D frame `params` unless it is the one asked for last.
    pub fn request_frame(&mut self, params: FrameParams, interactive: bool, scale: f32) {
        self.frame_scale = scale;
        if self.requested_frame.is_some_and(|(p, _, _)| p == params) {
            return;
        }
        let tag = self.next_tag();
        self.requested_frame = Some((params, tag, interactive));
        self.frame_kinds.push((tag, interactive));
        if self.frame_kinds.len() > 64 {
            self.frame_kinds.remove(0);
        }
        self.worker.send(Job::Frame { params, tag });
    }

    /// The parameters of the last 3D frame asked of the render thread.
    pub fn requested_frame_params(&self) -> Option<FrameParams> {
        self.requested_frame.map(|(p, _, _)| p)
    }

    /// Asks for view `view`'s slice unless it is the one asked for last.
    pub fn request_slice(&mut self, view: usize, request: ResliceRequest) {
        let s = &mut self.slices[view];
        s.geometry = Some(request.geometry);
        if s.requested.as_ref().is_some_and(|(r, _)| *r == request) {
            return;
        }
        let tag = self.next_tag();
        self.slices[view].requested = Some((request, tag));
        self.worker.send(Job::Slice { view, request, tag });
    }

    /// Writes a 3D frame at any resolution to `path` (a note comes back).
    pub fn export_frame(&self, params: FrameParams, path: std::path::PathBuf) {
        self.worker.send(Job::ExportFrame { params, path });
    }

    /// Whether every view shows what was last asked of it.
    pub fn settled(&self) -> bool {
        self.requested_frame.as_ref().is_some_and(|(_, tag, _)| *tag == self.shown_frame)
            && self.slices.iter().all(|s| s.requested.as_ref().is_none_or(|(_, tag)| *tag == s.shown_tag))
    }

    /// Takes what the render thread finished: newer frames and slices on
    /// screen, older ones dropped. Returns its messages for the user (a
    /// saved export, a failed frame).
    pub fn poll(&mut self, ctx: &egui::Context) -> Vec<String> {
        let mut notes = Vec::new();
        while let Ok(done) = self.worker.done.try_recv() {
            match done {
                Done::Adapter(a) => self.adapter = a,
                Done::Frame { image, ms, tag } => self.show_frame(ctx, &image, ms, tag),
                Done::Slice { view, values, tag } => {
                    if let Some(s) = self.slices.get_mut(view)
                        && tag >= s.shown_tag
                    {
                        s.shown_tag = tag;
                        s.values = Some(values);
                        s.texture = None;
                    }
                }
                Done::Exported(path) => notes.push(format!("saved {}", path.display())),
                Done::Error(e) => notes.push(e),
            }
        }
        notes
    }

    /// Shows frame `tag` unless a newer one is on screen, and notes what it
    /// cost per megapixel for the next request's size.
    fn show_frame(&mut self, ctx: &egui::Context, image: &image::RgbaImage, ms: f64, tag: u64) {
        if tag < self.shown_frame {
            return;
        }
        self.shown_frame = tag;
        self.frame_ms = Some(ms);
        let mpix = image.width() as f64 * image.height() as f64 / 1e6;
        if let Some(&(_, interactive)) = self.frame_kinds.iter().find(|(t, _)| *t == tag)
            && mpix > 0.0
        {
            self.frame_cost[interactive as usize] = Some(ms / mpix);
        }
        let img = super::to_color_image(image);
        match &mut self.texture_3d {
            Some(t) => t.set(img, egui::TextureOptions::LINEAR),
            None => self.texture_3d = Some(ctx.load_texture("3d", img, egui::TextureOptions::LINEAR)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mpr::{Orientation, Slab, SlabMode};

    #[test]
    fn a_view_asks_again_only_when_what_it_needs_changed() {
        let mut link = RenderLink::spawn(BackendChoice::Cpu, None, || {});
        let geometry =
            SliceGeometry::fit(Orientation::Axial, glam::DVec3::ZERO, [8, 8, 8], glam::DAffine3::IDENTITY, (16, 16));
        let plain = ResliceRequest { geometry, slab: None, clipping: Default::default() };
        link.request_slice(0, plain);
        link.request_slice(0, plain);
        assert_eq!(link.last_tag, 1, "the same slice is asked for once");
        let slab = Some(Slab { thickness_mm: 4.0, mode: SlabMode::Mip });
        link.request_slice(0, ResliceRequest { slab, ..plain });
        assert_eq!(link.last_tag, 2, "a new slab is a new slice");
        let mut clipping = crate::geometry::Clipping::default();
        clipping.push(crate::geometry::ClipPlane::new(glam::DVec3::ZERO, glam::DVec3::Z));
        link.request_slice(0, ResliceRequest { slab, clipping, ..plain });
        assert_eq!(link.last_tag, 3, "so is new clipping");

        let params = FrameParams::default();
        link.request_frame(params, false, 1.0);
        link.request_frame(params, false, 1.0);
        assert_eq!(link.last_tag, 4, "the same frame is asked for once");
        link.send_transfer(TransferFunction::default_for(
            crate::volume::Modality::Ct,
            crate::volume::ValueRange { min: 0.0, max: 1.0 },
        ));
        link.request_frame(params, false, 1.0);
        assert_eq!(link.last_tag, 5, "a new transfer function is a new frame");
        assert!(!link.settled(), "nothing came back yet");
    }
}
