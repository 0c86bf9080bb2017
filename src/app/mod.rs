//! The desktop viewer (eframe): the MDOS 3D view and three linked MPR views
//! in a 2×2 layout, loading in the background, presets, the light widget,
//! the transfer-function editor, clipping, screenshots, persisted settings.
//! Rendering happens on the worker thread; this module only draws egui.

mod controls;
mod loader;
mod views;
mod widgets;
mod worker;

pub use widgets::{light_disc_point, set_light_from_disc};

use crate::frame::FrameParams;
use crate::mpr::{LinkedCursor, Orientation, SliceColouring, SliceGeometry, SliceValues, default_window};
use crate::preset::{Preset, PresetModality};
use crate::render::BackendChoice;
use crate::transfer::{TransferFunction, WindowLevel};
use crate::volume::{Histogram, Modality, Volume};
use loader::Loading;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};
use worker::{Done, Job, Worker};

/// How the viewer starts.
#[derive(Clone, Debug, Default)]
pub struct ViewerOptions {
    /// Files or a DICOM folder; none shows the built-in phantom.
    pub paths: Vec<PathBuf>,
    /// Save a screenshot of the whole window here and exit.
    pub screenshot: Option<PathBuf>,
    /// Frames to draw before the screenshot (after the views are ready).
    pub frames: u32,
    /// A preset (name or file) to apply once the volume is loaded.
    pub preset: Option<Preset>,
    /// The largest decoded volume to accept (`None`: the default ceiling).
    pub max_memory: Option<u64>,
    /// The renderer to use, over the saved setting (`None`: the setting).
    pub backend: Option<BackendChoice>,
}

/// Whether a window can be opened at all.
pub fn has_display() -> bool {
    if cfg!(any(target_os = "windows", target_os = "macos")) {
        return true;
    }
    ["DISPLAY", "WAYLAND_DISPLAY"].iter().any(|v| std::env::var_os(v).is_some_and(|s| !s.is_empty()))
}

pub fn run(options: ViewerOptions) -> anyhow::Result<()> {
    if !has_display() {
        anyhow::bail!(
            "no display found (neither DISPLAY nor WAYLAND_DISPLAY is set): the viewer needs a window. \
             Render headless instead, e.g. `penumbra render --phantom shadow-scene -o frame.png` \
             or `penumbra slice <path> -o slice.png`"
        );
    }
    let native = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default().with_title("penumbra").with_inner_size([1440.0, 900.0]),
        persist_window: options.screenshot.is_none(),
        ..Default::default()
    };
    eframe::run_native("penumbra", native, Box::new(move |cc| Ok(Box::new(Viewer::new(cc, options)))))
        .map_err(|e| anyhow::anyhow!("the viewer could not start: {e}"))
}

/// The four views of the layout.
pub const VIEW_NAMES: [&str; 4] = ["3D", "Axial", "Coronal", "Sagittal"];
const MPR: [Orientation; 3] = [Orientation::Axial, Orientation::Coronal, Orientation::Sagittal];

/// What persists across runs (eframe storage, JSON).
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct Settings {
    /// The current look, as a preset (transfer function, shading, light, …).
    pub look: Option<Preset>,
    /// The view shown alone, if any.
    pub maximised: Option<usize>,
    pub background: [f32; 3],
    pub slab_mm: f64,
    pub slab_mode: String,
    /// Slices in the transfer function's colours instead of grey.
    pub slice_colours: bool,
    pub export_dir: String,
    pub screenshot_scale: u32,
    /// Which renderer draws the 3D view (auto: the CPU on a software adapter).
    pub backend: BackendChoice,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            look: None,
            maximised: None,
            background: [0.0; 3],
            slab_mm: 0.0,
            slab_mode: "mip".into(),
            slice_colours: false,
            export_dir: ".".into(),
            screenshot_scale: 1,
            backend: BackendChoice::Auto,
        }
    }
}

const STORAGE_KEY: &str = "penumbra-settings";

/// What a slice texture's colours depend on: the window, or the transfer
/// function (by its version) when the slices show its colours.
#[derive(Clone, Copy, Debug, PartialEq)]
enum SliceColouringKey {
    Window(WindowLevel),
    Transfer(u64),
}

/// An MPR view's latest slice and its texture.
#[derive(Default)]
pub struct SliceView {
    pub geometry: Option<SliceGeometry>,
    pub values: Option<SliceValues>,
    pub texture: Option<egui::TextureHandle>,
    /// What the texture was coloured with.
    texture_colouring: Option<SliceColouringKey>,
    requested: Option<(SliceGeometry, u64)>,
    shown_tag: u64,
}

/// A write whose target exists: done only once the user says "Replace".
pub struct PendingReplace {
    pub path: PathBuf,
    pub write: PendingWrite,
}

pub enum PendingWrite {
    /// Over the user preset of the same name.
    Preset(Box<Preset>),
    /// Bytes of an exported file.
    File(Vec<u8>),
}

pub struct Viewer {
    worker: Worker,
    wake: Arc<dyn Fn() + Send + Sync>,
    loading: Option<Loading>,
    pub volume: Option<Arc<Volume>>,
    pub volume_label: String,
    histogram: Option<Histogram>,
    pub error: Option<String>,
    pub notes: Vec<String>,
    /// A folder's series to choose from, and the paths it came from.
    pub series_choice: Option<(Vec<PathBuf>, Vec<crate::io::SeriesSummary>)>,
    pub settings: Settings,
    pub tf: TransferFunction,
    /// Counts changes of `tf` (slice textures in its colours follow it).
    tf_version: u64,
    pub params: FrameParams,
    pub preset_name: String,
    pub window: WindowLevel,
    pub cursor: LinkedCursor,
    pub slices: [SliceView; 3],
    texture_3d: Option<egui::TextureHandle>,
    frame_tag: u64,
    requested_frame: Option<(FrameParams, u64)>,
    /// The tag of the 3D frame on screen (later requests have larger tags).
    pub shown_frame: u64,
    pub frame_ms: Option<f64>,
    /// Measured cost of a frame in ms per megapixel: [idle, while dragging].
    pub frame_cost: [Option<f64>; 2],
    /// The fraction of the 3D view's resolution the last request used.
    pub frame_scale: f32,
    /// Which requested frames were interactive ones.
    frame_kinds: Vec<(u64, bool)>,
    pub adapter: String,
    last_interaction: Option<Instant>,
    /// The MPR view the mouse was last over (for new clip planes).
    pub active_view: usize,
    /// The normal of the oblique view that replaces the sagittal one, if on.
    pub oblique: Option<glam::DVec3>,
    /// Two points picked with shift-click, for a distance.
    pub measure: Vec<glam::DVec3>,
    pub hover_readout: Option<String>,
    pub show_help: bool,
    pub open_path: String,
    editor: widgets::EditorState,
    pub preset_status: Option<String>,
    pub new_preset_name: String,
    /// The ceiling on a decoded volume's size for every load.
    max_memory: Option<u64>,
    /// A write waiting for the user to say whether it may replace a file.
    pub pending_replace: Option<PendingReplace>,
    screenshot: Option<(PathBuf, u32)>,
    frames_drawn: u32,
    /// Applied to the next volume that loads (from the command line).
    pending_preset: Option<Preset>,
}

impl Viewer {
    pub fn new(cc: &eframe::CreationContext<'_>, options: ViewerOptions) -> Viewer {
        cc.egui_ctx.set_visuals(egui::Visuals::dark());
        let mut settings: Settings = cc
            .storage
            .and_then(|s| s.get_string(STORAGE_KEY))
            .and_then(|json| serde_json::from_str(&json).ok())
            .unwrap_or_default();
        if let Some(b) = options.backend {
            settings.backend = b;
        }
        let ctx = cc.egui_ctx.clone();
        let wake: Arc<dyn Fn() + Send + Sync> = Arc::new(move || ctx.request_repaint());
        let w = wake.clone();
        let worker = Worker::spawn(settings.backend, move || w());
        let mut viewer = Viewer {
            worker,
            wake,
            loading: None,
            volume: None,
            volume_label: String::new(),
            histogram: None,
            error: None,
            notes: Vec::new(),
            series_choice: None,
            settings,
            tf: TransferFunction::default_for(Modality::Ct, crate::volume::ValueRange { min: -1000.0, max: 1000.0 }),
            tf_version: 0,
            params: FrameParams::default(),
            preset_name: String::new(),
            window: WindowLevel { width: 400.0, centre: 40.0 },
            cursor: LinkedCursor { point_mm: glam::DVec3::ZERO },
            slices: Default::default(),
            texture_3d: None,
            frame_tag: 0,
            requested_frame: None,
            shown_frame: 0,
            frame_ms: None,
            frame_cost: [None; 2],
            frame_scale: 1.0,
            frame_kinds: Vec::new(),
            adapter: "starting…".into(),
            last_interaction: None,
            active_view: 1,
            measure: Vec::new(),
            oblique: None,
            hover_readout: None,
            show_help: false,
            open_path: String::new(),
            editor: Default::default(),
            preset_status: None,
            new_preset_name: "My preset".into(),
            pending_replace: None,
            screenshot: options.screenshot.map(|p| (p, options.frames.max(1))),
            frames_drawn: 0,
            pending_preset: options.preset,
            max_memory: options.max_memory,
        };
        if options.paths.is_empty() {
            let first_run = viewer.settings.look.is_none();
            let phantom = crate::phantom::PhantomKind::ShadowScene;
            viewer.set_volume(phantom.generate([96, 96, 96]), "phantom: shadow scene (sphere over a plate)".into());
            if first_run && let Ok(p) = crate::preset::find("CT Bone (soft tissue clear)", None) {
                viewer.apply_preset(&p);
            }
        } else {
            viewer.open(options.paths, None);
        }
        viewer
    }

    /// Starts loading `paths` in the background.
    pub fn open(&mut self, paths: Vec<PathBuf>, series_uid: Option<String>) {
        self.error = None;
        self.series_choice = None;
        let wake = self.wake.clone();
        self.loading = Some(Loading::start(paths, series_uid, self.max_memory, move || wake()));
    }

    pub fn is_loading(&self) -> bool {
        self.loading.is_some()
    }

    pub fn cancel_loading(&mut self) {
        if let Some(l) = self.loading.take() {
            self.notes.push(format!("cancelled loading {}", display_paths(&l.paths)));
        }
    }

    /// Draws with `backend` from now on: a new render thread, given the
    /// volume and the look; the views are drawn again.
    pub fn set_backend(&mut self, backend: BackendChoice) {
        self.settings.backend = backend;
        let w = self.wake.clone();
        self.worker = Worker::spawn(backend, move || w());
        self.adapter = "starting…".into();
        if let Some(v) = &self.volume {
            self.worker.send(Job::Volume(v.clone()));
            self.worker.send(Job::Transfer(self.tf.clone()));
        }
        self.requested_frame = None;
        self.frame_cost = [None; 2];
        for s in &mut self.slices {
            s.requested = None;
        }
    }

    /// Makes `volume` current: views re-centred, a look for its modality.
    pub fn set_volume(&mut self, volume: Volume, label: String) {
        let volume = Arc::new(volume);
        self.notes = volume.warnings().iter().map(|w| format!("warning: {w}")).collect();
        self.histogram = Some(volume.histogram(256));
        self.cursor = LinkedCursor::centred(volume.dims(), volume.world_from_index());
        self.measure.clear();
        self.volume_label = label;
        self.worker.send(Job::Volume(volume.clone()));
        self.volume = Some(volume.clone());
        let look = self.settings.look.clone().filter(|p| p.modality.matches(volume.modality()));
        match look {
            Some(p) => self.apply_preset(&p),
            None => {
                let fallback = default_preset_for(volume.modality());
                match fallback {
                    Some(p) => self.apply_preset(&p),
                    None => {
                        self.tf = TransferFunction::default_for(volume.modality(), volume.value_range());
                        self.transfer_changed();
                        self.window = default_window(&volume);
                    }
                }
            }
        }
        if let Some(p) = self.pending_preset.take() {
            self.apply_preset(&p);
        }
        self.params.clipping = Default::default();
        // A three-quarter view from the front: depth reads better than head-on.
        self.params.camera = crate::geometry::Camera {
            azimuth_rad: 25f64.to_radians(),
            elevation_rad: 20f64.to_radians(),
            zoom: 1.2,
            ..Default::default()
        };
        self.requested_frame = None;
        for s in &mut self.slices {
            *s = SliceView::default();
        }
    }

    pub fn apply_preset(&mut self, preset: &Preset) {
        let min_spacing = self.volume.as_ref().map_or(1.0, |v| v.spacing_mm().min_element());
        self.tf = preset.transfer_function();
        self.params = preset.apply(self.params, min_spacing);
        if let Some(w) = preset.window {
            self.window = w;
        } else if let Some(v) = &self.volume {
            self.window = default_window(v);
        }
        self.preset_name = preset.name.clone();
        self.transfer_changed();
        self.remember_look();
    }

    /// The current look, kept for the next run.
    fn remember_look(&mut self) {
        let Some(v) = &self.volume else { return };
        let modality = PresetModality::for_volume(v.modality());
        let name = if self.preset_name.is_empty() { "last session".to_string() } else { self.preset_name.clone() };
        let min = v.spacing_mm().min_element();
        self.settings.look = Some(Preset::capture(&name, modality, &self.tf, &self.params, min, Some(self.window)));
    }

    /// The plane slice view `view` (0 axial, 1 coronal, 2 sagittal or oblique) shows.
    pub fn orientation(&self, view: usize) -> Orientation {
        match (view, self.oblique) {
            (2, Some(normal)) => Orientation::Oblique { normal },
            _ => MPR[view.min(2)],
        }
    }

    pub fn colouring(&self) -> SliceColouring {
        match &self.volume {
            Some(v) if self.settings.slice_colours => SliceColouring::transfer(&self.tf, v.value_range()),
            _ => SliceColouring::Window(self.window),
        }
    }

    fn colouring_key(&self) -> SliceColouringKey {
        if self.settings.slice_colours {
            SliceColouringKey::Transfer(self.tf_version)
        } else {
            SliceColouringKey::Window(self.window)
        }
    }

    /// `tf` changed: tell the render thread and the slice views.
    fn transfer_changed(&mut self) {
        self.tf_version += 1;
        self.worker.send(Job::Transfer(self.tf.clone()));
    }

    /// Marks an interaction: frames are drawn fast until it settles.
    fn touch(&mut self) {
        self.last_interaction = Some(Instant::now());
    }

    /// The parameters of the last 3D frame asked of the render thread.
    pub fn requested_frame_params(&self) -> Option<FrameParams> {
        self.requested_frame.map(|(p, _)| p)
    }

    fn wants_full_quality(&self) -> bool {
        self.screenshot.is_some()
    }

    fn interacting(&self) -> bool {
        self.last_interaction.is_some_and(|t| t.elapsed() < Duration::from_millis(300))
    }

    fn poll(&mut self, ctx: &egui::Context) {
        if let Some(l) = &self.loading
            && let Some(result) = l.poll()
        {
            let paths = self.loading.take().map(|l| l.paths.clone()).unwrap_or_default();
            match result {
                Ok(v) => self.set_volume(v, display_paths(&paths)),
                Err(crate::io::LoadError::MultipleSeries { series, .. }) => {
                    self.series_choice = Some((paths, series));
                }
                Err(e) => self.error = Some(e.to_string()),
            }
        }
        while let Ok(done) = self.worker.done.try_recv() {
            match done {
                Done::Adapter(a) => self.adapter = a,
                Done::Frame { image, ms, tag } => {
                    if tag >= self.shown_frame {
                        self.shown_frame = tag;
                        self.frame_ms = Some(ms);
                        let mpix = image.width() as f64 * image.height() as f64 / 1e6;
                        if let Some(&(_, interactive)) = self.frame_kinds.iter().find(|(t, _)| *t == tag)
                            && mpix > 0.0
                        {
                            self.frame_cost[interactive as usize] = Some(ms / mpix);
                        }
                        let img = to_color_image(&image);
                        match &mut self.texture_3d {
                            Some(t) => t.set(img, egui::TextureOptions::LINEAR),
                            None => self.texture_3d = Some(ctx.load_texture("3d", img, egui::TextureOptions::LINEAR)),
                        }
                    }
                }
                Done::Slice { view, values, tag } => {
                    if let Some(s) = self.slices.get_mut(view)
                        && tag >= s.shown_tag
                    {
                        s.shown_tag = tag;
                        s.values = Some(values);
                        s.texture = None;
                    }
                }
                Done::Exported(path) => self.notes.push(format!("saved {}", path.display())),
                Done::Error(e) => self.notes.push(e),
            }
        }
    }

    /// Whether every view shows what was last asked of it.
    fn views_settled(&self) -> bool {
        self.loading.is_none()
            && self.requested_frame.as_ref().is_some_and(|(_, tag)| *tag == self.shown_frame)
            && self.slices.iter().all(|s| s.requested.is_none_or(|(_, tag)| tag == s.shown_tag))
    }

    fn screenshot_when_ready(&mut self, ctx: &egui::Context) {
        let Some((path, frames)) = self.screenshot.clone() else { return };
        if !self.views_settled() || self.interacting() {
            ctx.request_repaint();
            return;
        }
        self.frames_drawn += 1;
        if self.frames_drawn < frames {
            ctx.request_repaint();
            return;
        }
        self.screenshot = None;
        let close = ctx.clone();
        ctx.request_screenshot(move |image| {
            // `view --screenshot` checked the file (or was given --force).
            match save_screenshot(&image, &path, true) {
                Ok(()) => eprintln!("wrote {}", path.display()),
                Err(e) => eprintln!("penumbra: error: {}: {e}", path.display()),
            }
            close.send_viewport_cmd(egui::ViewportCommand::Close);
        });
    }

    fn handle_dropped_files(&mut self, ctx: &egui::Context) {
        let dropped: Vec<PathBuf> = ctx.input(|i| i.raw.dropped_files.iter().map(|f| f.path().to_path_buf()).collect());
        if !dropped.is_empty() {
            self.open(dropped, None);
        }
    }

    fn shortcuts(&mut self, ctx: &egui::Context) {
        let (help, reset, maximise, escape) = ctx.input(|i| {
            (
                i.key_pressed(egui::Key::F1),
                i.key_pressed(egui::Key::R) && i.modifiers.command,
                i.key_pressed(egui::Key::M) && i.modifiers.command,
                i.key_pressed(egui::Key::Escape),
            )
        });
        if help {
            self.show_help = !self.show_help;
        }
        if reset {
            self.reset_view();
        }
        if maximise {
            self.settings.maximised = match self.settings.maximised {
                Some(_) => None,
                None => Some(0),
            };
        }
        if escape {
            self.settings.maximised = None;
            self.measure.clear();
        }
    }

    pub fn reset_view(&mut self) {
        self.params.camera = crate::geometry::Camera {
            azimuth_rad: 25f64.to_radians(),
            elevation_rad: 20f64.to_radians(),
            zoom: 1.2,
            ..Default::default()
        };
        if let Some(v) = &self.volume {
            self.cursor = LinkedCursor::centred(v.dims(), v.world_from_index());
        }
        self.touch();
    }
}

impl eframe::App for Viewer {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        let ctx = ui.ctx().clone();
        self.poll(&ctx);
        self.handle_dropped_files(&ctx);
        self.shortcuts(&ctx);
        controls::top_bar(self, ui);
        controls::status_bar(self, ui);
        controls::side_panel(self, ui);
        views::central(self, ui);
        controls::dialogs(self, &ctx);
        if self.interacting() {
            // Come back for the full-quality frame once the drag settles.
            ctx.request_repaint_after(Duration::from_millis(320));
        }
        if self.loading.is_some() {
            ctx.request_repaint_after(Duration::from_millis(100));
        }
        self.screenshot_when_ready(&ctx);
    }

    fn save(&mut self, storage: &mut dyn eframe::Storage) {
        self.remember_look();
        if let Ok(json) = serde_json::to_string(&self.settings) {
            storage.set_string(STORAGE_KEY, json);
        }
    }
}

/// Writes a window screenshot as PNG (temporary file and rename).
pub fn save_screenshot(image: &egui::ColorImage, path: &std::path::Path, overwrite: bool) -> Result<(), String> {
    let (w, h) = (image.size[0] as u32, image.size[1] as u32);
    let bytes: Vec<u8> = image.pixels.iter().flat_map(|c| c.to_array()).collect();
    let img = image::RgbaImage::from_raw(w, h, bytes).ok_or("a screenshot of unexpected size")?;
    crate::io::write_atomically(path, overwrite, |out| {
        img.write_to(out, image::ImageFormat::Png).map_err(std::io::Error::other)
    })
    .map_err(|e| e.to_string())
}

fn display_paths(paths: &[PathBuf]) -> String {
    match paths {
        [one] => one.display().to_string(),
        [first, ..] => format!("{} (+{} more)", first.display(), paths.len() - 1),
        [] => String::new(),
    }
}

fn to_color_image(img: &image::RgbaImage) -> egui::ColorImage {
    egui::ColorImage::from_rgba_unmultiplied([img.width() as usize, img.height() as usize], img.as_raw())
}

/// The built-in preset a volume of this modality opens with.
fn default_preset_for(modality: Modality) -> Option<Preset> {
    let name = match modality {
        Modality::Ct => "CT Bone",
        Modality::Us => "US Generic",
        Modality::Mr => "MR Default",
        _ => return None,
    };
    crate::preset::find(name, None).ok()
}
