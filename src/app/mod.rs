//! The desktop viewer (eframe): the MDOS 3D view and three linked MPR views
//! in a 2×2 layout, loading in the background, presets, the light widget,
//! the transfer-function editor, clipping, screenshots, persisted settings.
//! Rendering happens on the worker thread; this module only draws egui.
//!
//! The viewer's state has four owners: [`Settings`] (persisted between
//! runs), [`Study`] (the open volume and how the user looks at it),
//! [`RenderLink`] (the render thread, its requests and results, the
//! textures) and [`UiState`] (dialogs, fields, messages). Panels and views
//! are `*_ui` functions over the [`Viewer`] that holds them; preset file
//! actions live in `preset_files`, outside the drawing code.

mod controls;
mod link;
mod loader;
mod movie_export;
mod pacs;
mod preset_files;
mod study;
mod timeline;
mod views;
mod widgets;
mod worker;

pub use widgets::{light_disc_point, set_light_from_disc};

pub use link::{RenderLink, SliceView};
pub use pacs::{PacsDialog, PacsSettings, SavedServer};
pub use preset_files::{PendingReplace, PendingWrite, PresetList};
pub use study::Study;

use crate::frame::FrameParams;
use crate::mpr::{LinkedCursor, SlabMode, SliceColouring, default_window};
use crate::preset::Preset;
use crate::render::BackendChoice;
use crate::transfer::TransferFunction;
use crate::volume::Modality;
use loader::{Loaded, Loading};
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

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
    /// The channel and level of a multiscale store (OME-Zarr).
    pub part: crate::io::Part,
    /// The GPU memory a volume may take (bricks beyond it); `None`: what
    /// the adapter allows.
    pub gpu_memory: Option<u64>,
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
    /// An unknown saved mode reads as MIP (the rest of the settings stay).
    #[serde(deserialize_with = "slab_mode_or_mip")]
    pub slab_mode: SlabMode,
    /// Slices in the transfer function's colours instead of grey.
    pub slice_colours: bool,
    pub export_dir: String,
    pub screenshot_scale: u32,
    /// Which renderer draws the 3D view (auto: the CPU on a software adapter).
    pub backend: BackendChoice,
    /// The GPU memory a volume may take, bytes (`None`: what the adapter
    /// allows); beyond it the volume is drawn from bricks.
    pub gpu_memory: Option<u64>,
    /// PACS servers (URL and user name, never a secret) and timeouts.
    pub pacs: PacsSettings,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            look: None,
            maximised: None,
            background: [0.0; 3],
            slab_mm: 0.0,
            slab_mode: SlabMode::Mip,
            slice_colours: false,
            export_dir: ".".into(),
            screenshot_scale: 1,
            backend: BackendChoice::Auto,
            gpu_memory: None,
            pacs: PacsSettings::default(),
        }
    }
}

const STORAGE_KEY: &str = "penumbra-settings";

fn slab_mode_or_mip<'de, D: serde::Deserializer<'de>>(d: D) -> Result<SlabMode, D::Error> {
    let name = <String as serde::Deserialize>::deserialize(d)?;
    Ok(name.parse().unwrap_or(SlabMode::Mip))
}

/// What the panels and dialogs hold between repaints, none of it kept
/// across runs.
#[derive(Default)]
pub struct UiState {
    /// Why the last open failed (the error window).
    pub error: Option<String>,
    /// Messages for the user (warnings of the volume, saved files).
    pub notes: Vec<String>,
    /// A folder's series to choose from, and the paths it came from.
    pub series_choice: Option<(Vec<PathBuf>, Vec<crate::io::SeriesSummary>)>,
    /// The view the mouse was last over (for new clip planes).
    pub active_view: usize,
    pub hover_readout: Option<String>,
    pub show_help: bool,
    /// The "Open:" field.
    pub open_path: String,
    editor: widgets::EditorState,
    pub presets: PresetList,
    pub preset_status: Option<String>,
    pub new_preset_name: String,
    /// A write waiting for the user to say whether it may replace a file.
    pub pending_replace: Option<PendingReplace>,
    /// When the user last moved something: frames are fast until it settles.
    last_interaction: Option<Instant>,
}

/// A `view --screenshot` run: where the picture goes and how many
/// settled frames come first.
struct ScreenshotRun {
    path: PathBuf,
    frames: u32,
    drawn: u32,
}

/// The viewer: persisted settings, the open study, the link to the
/// render thread and the UI's own state, each owned apart.
pub struct Viewer {
    pub settings: Settings,
    pub study: Study,
    pub link: RenderLink,
    pub ui: UiState,
    /// Repaints the UI (from the loader and render threads).
    wake: Arc<dyn Fn() + Send + Sync>,
    loading: Option<Loading>,
    /// The ceiling on a decoded volume's size for every load.
    max_memory: Option<u64>,
    /// The channel and level of a multiscale store, for every load.
    part: crate::io::Part,
    /// For inputs given as URLs: timeouts, the credentials the PACS dialog
    /// was given (in memory only) or the environment's, the cache.
    pub network: crate::io::dicomweb::NetworkOptions,
    screenshot: Option<ScreenshotRun>,
    /// Applied to the next volume that loads (from the command line).
    pending_preset: Option<Preset>,
    /// A 4D volume's time points (`None` for a 3D one).
    pub timeline: Option<timeline::Timeline>,
    /// File ▸ Open from PACS.
    pub pacs: PacsDialog,
    /// The Screenshots panel's movie.
    pub movie: movie_export::MovieExport,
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
        if let Some(bytes) = options.gpu_memory {
            settings.gpu_memory = Some(bytes);
        }
        let ctx = cc.egui_ctx.clone();
        let wake: Arc<dyn Fn() + Send + Sync> = Arc::new(move || ctx.request_repaint());
        let w = wake.clone();
        let link = RenderLink::spawn(settings.backend, settings.gpu_memory, move || w());
        let mut viewer = Viewer {
            settings,
            study: Study::default(),
            link,
            ui: UiState { active_view: 1, new_preset_name: "My preset".into(), ..Default::default() },
            wake,
            loading: None,
            max_memory: options.max_memory,
            part: options.part,
            network: Default::default(),
            screenshot: options.screenshot.map(|path| ScreenshotRun { path, frames: options.frames.max(1), drawn: 0 }),
            pending_preset: options.preset,
            timeline: None,
            pacs: PacsDialog::default(),
            movie: Default::default(),
        };
        if options.paths.is_empty() {
            let first_run = viewer.settings.look.is_none();
            let phantom = crate::phantom::PhantomKind::ShadowScene;
            viewer.set_volume(
                Loaded::new(phantom.generate([96, 96, 96])),
                "phantom: shadow scene (sphere over a plate)".into(),
            );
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
        self.ui.error = None;
        self.ui.series_choice = None;
        let wake = self.wake.clone();
        let request = loader::Request { paths, series_uid, time_point: None, part: self.part };
        self.loading = Some(Loading::start(request, self.max_memory, self.network.clone(), move || wake()));
    }

    pub fn is_loading(&self) -> bool {
        self.loading.is_some()
    }

    pub fn cancel_loading(&mut self) {
        if let Some(l) = self.loading.take() {
            self.ui.notes.push(format!("cancelled loading {}", display_paths(&l.paths)));
        }
    }

    /// Draws with `backend` from now on: a new render thread, given the
    /// volume and the look; the views are drawn again.
    pub fn set_backend(&mut self, backend: BackendChoice) {
        self.settings.backend = backend;
        let w = self.wake.clone();
        self.link.restart(backend, move || w(), &self.study);
    }

    /// Keeps volumes within `bytes` of GPU memory from now on (`None`: what
    /// the adapter allows); the views are drawn again.
    pub fn set_gpu_memory(&mut self, bytes: Option<u64>) {
        self.settings.gpu_memory = bytes;
        self.link.set_gpu_memory(bytes);
    }

    /// Makes `volume` current: views re-centred, a look for its modality.
    pub fn set_volume(&mut self, loaded: Loaded, label: String) {
        let volume = Arc::new(loaded.volume);
        self.ui.notes = volume.warnings().iter().map(|w| format!("warning: {w}")).collect();
        self.timeline = None;
        let study = &mut self.study;
        study.histogram = Some(loaded.histogram);
        study.cursor = LinkedCursor::centred(volume.dims(), volume.world_from_index());
        study.measure.clear();
        study.label = label;
        study.volume = Some(volume.clone());
        study.finer = loaded.finer;
        self.link.send_volume(volume.clone(), study.finer.clone());
        let look = self.settings.look.clone().filter(|p| p.modality.matches(volume.modality()));
        match look.or_else(|| default_preset_for(volume.modality())) {
            Some(p) => self.apply_preset(&p),
            None => {
                self.study.tf = TransferFunction::default_for(volume.modality(), volume.value_range());
                self.transfer_changed();
                self.study.window = default_window(&volume);
            }
        }
        if let Some(p) = self.pending_preset.take() {
            self.apply_preset(&p);
        }
        self.study.params.clipping = Default::default();
        self.study.params.camera = Study::start_camera();
        self.link.clear_slices();
    }

    pub fn apply_preset(&mut self, preset: &Preset) {
        let study = &mut self.study;
        study.tf = preset.transfer_function();
        study.params = preset.apply(study.params, study.min_spacing_mm());
        if let Some(w) = preset.window {
            study.window = w;
        } else if let Some(v) = &study.volume {
            study.window = default_window(v);
        }
        study.preset_name = preset.name.clone();
        self.transfer_changed();
        self.remember_look();
    }

    /// The current look, kept for the next run.
    fn remember_look(&mut self) {
        let name = if self.study.preset_name.is_empty() { "last session" } else { &self.study.preset_name };
        if let Some(look) = self.study.capture(name) {
            self.settings.look = Some(look);
        }
    }

    /// The slices' colouring as the settings ask for it.
    pub fn colouring(&self) -> SliceColouring {
        self.study.colouring(self.settings.slice_colours)
    }

    /// The transfer function changed: tell the render thread and the slice views.
    fn transfer_changed(&mut self) {
        self.study.tf_version += 1;
        self.link.send_transfer(self.study.tf.clone());
    }

    /// Marks an interaction: frames are drawn fast until it settles.
    fn touch(&mut self) {
        self.ui.last_interaction = Some(Instant::now());
    }

    /// The parameters of the last 3D frame asked of the render thread.
    pub fn requested_frame_params(&self) -> Option<FrameParams> {
        self.link.requested_frame_params()
    }

    fn wants_full_quality(&self) -> bool {
        self.screenshot.is_some()
    }

    fn interacting(&self) -> bool {
        self.ui.last_interaction.is_some_and(|t| t.elapsed() < Duration::from_millis(300))
    }

    fn poll(&mut self, ctx: &egui::Context) {
        if let Some(l) = &self.loading
            && let Some(result) = l.poll()
        {
            let (paths, series_uid) =
                self.loading.take().map(|l| (l.paths.clone(), l.series_uid.clone())).unwrap_or_default();
            match result {
                Ok(loaded) => {
                    self.set_volume(loaded, display_paths(&paths));
                    let (volume, histogram) = (&self.study.volume, &self.study.histogram);
                    let shown = volume.as_ref().zip(histogram.as_ref()).expect("just set");
                    self.timeline = timeline::Timeline::of(shown, paths, series_uid);
                }
                Err(crate::io::LoadError::MultipleSeries { series, .. }) => {
                    self.ui.series_choice = Some((paths, series));
                }
                Err(e) => self.ui.error = Some(e.to_string()),
            }
        }
        timeline::poll(self, ctx);
        movie_export::poll(self);
        let notes = self.link.poll(ctx);
        self.ui.notes.extend(notes);
    }

    /// Whether every view shows what was last asked of it.
    fn views_settled(&self) -> bool {
        self.loading.is_none() && self.link.settled()
    }

    fn screenshot_when_ready(&mut self, ctx: &egui::Context) {
        if self.screenshot.is_none() {
            return;
        }
        if !self.views_settled() || self.interacting() {
            ctx.request_repaint();
            return;
        }
        let Some(run) = &mut self.screenshot else { return };
        run.drawn += 1;
        if run.drawn < run.frames {
            ctx.request_repaint();
            return;
        }
        let Some(ScreenshotRun { path, .. }) = self.screenshot.take() else { return };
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
            self.ui.show_help = !self.ui.show_help;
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
            self.study.measure.clear();
        }
    }

    pub fn reset_view(&mut self) {
        self.study.params.camera = Study::start_camera();
        if let Some(v) = &self.study.volume {
            self.study.cursor = LinkedCursor::centred(v.dims(), v.world_from_index());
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
        timeline::keys(self, &ctx);
        controls::top_bar_ui(self, ui);
        controls::status_bar_ui(self, ui);
        timeline::timeline_ui(self, ui);
        controls::side_panel_ui(self, ui);
        views::central_ui(self, ui);
        controls::dialogs_ui(self, &ctx);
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn settings_saved_before_the_slab_mode_was_typed_still_load() {
        let old: Settings = serde_json::from_str(r#"{"slab_mm": 5.0, "slab_mode": "minip"}"#).unwrap();
        assert_eq!((old.slab_mm, old.slab_mode), (5.0, SlabMode::MinIp));
        let back: Settings = serde_json::from_str(&serde_json::to_string(&old).unwrap()).unwrap();
        assert_eq!(back.slab_mode, SlabMode::MinIp);
        // An unknown mode loses only itself, not the look or the folders.
        let odd: Settings = serde_json::from_str(r#"{"slab_mode": "maximum", "export_dir": "/x"}"#).unwrap();
        assert_eq!((odd.slab_mode, odd.export_dir.as_str()), (SlabMode::Mip, "/x"));
    }
}
