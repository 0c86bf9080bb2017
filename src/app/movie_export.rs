//! The Screenshots panel's movie: the 3D view as it is now, turned once
//! round (the camera or the light) or stepped through a 4D volume's time
//! points, drawn by the CPU renderer in the background at the screenshot
//! scale and written beside the screenshots as GIF or animated PNG.

use super::Viewer;
use crate::frame::{FrameParams, FramePlan};
use crate::io::{LoadOptions, load_paths};
use crate::movie::Motion;
use crate::transfer::TransferFunction;
use crate::volume::Volume;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::sync::mpsc::{Receiver, TryRecvError, channel};

pub struct MovieExport {
    pub motion: Motion,
    pub fps: f64,
    /// Animated PNG (lossless) instead of GIF.
    pub apng: bool,
    running: Option<Running>,
}

impl Default for MovieExport {
    fn default() -> Self {
        MovieExport { motion: Motion::Turntable(36), fps: 12.0, apng: false, running: None }
    }
}

impl MovieExport {
    pub fn is_running(&self) -> bool {
        self.running.is_some()
    }
}

/// A movie being drawn: frames done of all, Cancel, the written file.
struct Running {
    done: Arc<AtomicU32>,
    total: u32,
    cancel: Arc<AtomicBool>,
    result: Receiver<Result<PathBuf, String>>,
}

impl Drop for Running {
    fn drop(&mut self) {
        self.cancel.store(true, Ordering::Relaxed);
    }
}

/// Where each frame's volume comes from: the one shown, or each time point
/// of the input loaded in turn.
enum Frames {
    Shown(Arc<Volume>),
    TimePoints { paths: Vec<PathBuf>, options: Box<LoadOptions> },
}

/// Starts drawing the movie the panel asks for.
pub fn start(app: &mut Viewer) {
    let (Some(volume), Some(params)) = (app.study.volume.clone(), super::views::export_frame_params(app)) else {
        return;
    };
    let movie = &app.movie;
    let (frames, count) = match (movie.motion, &app.timeline) {
        (Motion::Time, Some(timeline)) => {
            let (paths, options) = timeline.source(app.max_memory, app.part, &app.network);
            (Frames::TimePoints { paths, options: Box::new(options) }, timeline.count as u32)
        }
        (Motion::Time, None) => return,
        (m, _) => (Frames::Shown(volume), m.frame_count(1)),
    };
    // Every frame is kept until the file is written: within the ceiling.
    let bytes = count as u64 * params.width as u64 * params.height as u64 * 4;
    let (ceiling, source) = crate::io::memory_limit(&LoadOptions { max_bytes: app.max_memory, ..Default::default() });
    if bytes > ceiling {
        app.ui.notes.push(format!(
            "a movie of {count} frames of {}×{} needs {}, over the {} ceiling ({source}): fewer frames or a smaller scale",
            params.width,
            params.height,
            crate::io::human_bytes(bytes),
            crate::io::human_bytes(ceiling)
        ));
        return;
    }
    let ext = if movie.apng { "png" } else { "gif" };
    let path = super::views::export_path(app, "movie", ext);
    let (motion, fps, tf) = (movie.motion, movie.fps, app.study.tf.clone());
    let (done, cancel) = (Arc::new(AtomicU32::new(0)), Arc::new(AtomicBool::new(false)));
    let (tx, result) = channel();
    let (d, c, wake) = (done.clone(), cancel.clone(), app.wake.clone());
    std::thread::Builder::new()
        .name("penumbra-movie".into())
        .spawn(move || {
            let drawn = draw(&frames, motion, count, &params, &tf, &d, &c);
            let written = drawn.and_then(|images| crate::movie::write(&path, false, images, fps).map(|()| path));
            let _ = tx.send(written);
            wake();
        })
        .expect("spawn a movie thread");
    app.movie.running = Some(Running { done, total: count, cancel, result });
}

/// Every frame, on the CPU renderer; stops early when cancelled.
fn draw(
    frames: &Frames,
    motion: Motion,
    count: u32,
    params: &FrameParams,
    tf: &TransferFunction,
    done: &AtomicU32,
    cancel: &AtomicBool,
) -> Result<Vec<image::RgbaImage>, String> {
    let shown = match frames {
        Frames::Shown(v) => Some((v.clone(), crate::reference::Prepared::of(v))),
        Frames::TimePoints { .. } => None,
    };
    let mut images = Vec::new();
    for i in 0..count {
        if cancel.load(Ordering::Relaxed) {
            return Err("movie cancelled".into());
        }
        let (t, p) = motion.frame(params, i, count);
        let image = match (&shown, frames) {
            (Some((volume, prepared)), _) => render(volume, prepared, tf, &p),
            (None, Frames::TimePoints { paths, options }) => {
                let options = LoadOptions { time_point: Some(t), ..(**options).clone() };
                let volume = load_paths(paths, &options).map_err(|e| e.to_string())?;
                render(&volume, &crate::reference::Prepared::of(&volume), tf, &p)
            }
            (None, Frames::Shown(_)) => unreachable!("a shown volume is prepared"),
        };
        images.push(image);
        done.store(i + 1, Ordering::Relaxed);
    }
    Ok(images)
}

fn render(
    volume: &Volume,
    prepared: &crate::reference::Prepared,
    tf: &TransferFunction,
    p: &FrameParams,
) -> image::RgbaImage {
    crate::reference::render_prepared(volume, prepared, tf, &FramePlan::for_volume(volume, p))
}

/// Collects a finished movie: the file in the messages, or why not.
pub fn poll(app: &mut Viewer) {
    let Some(running) = &app.movie.running else { return };
    let result = match running.result.try_recv() {
        Ok(r) => r,
        Err(TryRecvError::Empty) => return,
        Err(TryRecvError::Disconnected) => Err("the movie stopped unexpectedly".into()),
    };
    app.movie.running = None;
    app.ui.notes.push(match result {
        Ok(path) => format!("saved {}", path.display()),
        Err(e) => e,
    });
}

/// The panel's movie row.
pub fn movie_ui(app: &mut Viewer, ui: &mut egui::Ui) {
    let four_d = app.timeline.is_some();
    let movie = &mut app.movie;
    if let Some(r) = &movie.running {
        let done = r.done.load(Ordering::Relaxed);
        let mut cancel = false;
        ui.horizontal(|ui| {
            ui.add(
                egui::ProgressBar::new(done as f32 / r.total.max(1) as f32)
                    .desired_width(160.0)
                    .text(format!("movie {done} of {} frames", r.total)),
            );
            cancel = ui.button("Cancel movie").clicked();
        });
        if cancel {
            movie.running = None;
            app.ui.notes.push("movie cancelled".into());
        }
        ui.ctx().request_repaint_after(std::time::Duration::from_millis(100));
        return;
    }
    ui.horizontal(|ui| {
        ui.label("movie");
        let frames = movie.motion.frame_count(1).max(2);
        egui::ComboBox::from_id_salt("movie-motion").selected_text(movie.motion.name()).show_ui(ui, |ui| {
            ui.selectable_value(&mut movie.motion, Motion::Turntable(frames), Motion::Turntable(0).name());
            ui.selectable_value(&mut movie.motion, Motion::LightSweep(frames), Motion::LightSweep(0).name());
            if four_d {
                ui.selectable_value(&mut movie.motion, Motion::Time, Motion::Time.name());
            }
        });
        if let Motion::Turntable(n) | Motion::LightSweep(n) = &mut movie.motion {
            ui.add(egui::DragValue::new(n).range(2..=720).suffix(" frames"));
        }
        ui.add(egui::DragValue::new(&mut movie.fps).range(0.5..=60.0).speed(0.1).suffix(" fps"));
        ui.selectable_value(&mut movie.apng, false, "GIF");
        ui.selectable_value(&mut movie.apng, true, "PNG");
    });
    if !four_d && movie.motion == Motion::Time {
        movie.motion = Motion::Turntable(36);
    }
    if ui.button("Save movie").clicked() {
        start(app);
    }
}
