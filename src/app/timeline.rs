//! A 4D volume's time points in the viewer: the timeline under the views
//! (slider, play/pause, loop, frames per second, `,` and `.` to step), the
//! time points loaded on demand from the same input, the next one
//! prefetched while the current one shows, the least recently shown
//! dropped beyond a memory budget. The views keep their camera, look,
//! crosshair and clipping from one time point to the next.

use super::Viewer;
use super::loader::{Loaded, Loading};
use crate::volume::{Histogram, Volume};
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Memory the loaded time points may take together (at least two are kept).
const BUDGET_BYTES: usize = 1 << 30;

/// A time point as the views show it.
type Shown = (Arc<Volume>, Histogram);

pub struct Timeline {
    /// The input the volume came from: its other time points load from it.
    paths: Vec<PathBuf>,
    series_uid: Option<String>,
    pub count: usize,
    /// The time point shown.
    pub current: usize,
    pub playing: bool,
    pub looping: bool,
    pub fps: f32,
    /// Each time point's time in seconds, where the file gives it.
    times_s: Option<Vec<f64>>,
    /// When the shown time point changed during playback.
    shown_at: Instant,
    /// Loaded time points with their histograms, the most recently shown last.
    loaded: Vec<(usize, Shown)>,
    /// The time point being loaded.
    pending: Option<(usize, Loading)>,
}

impl Timeline {
    /// A timeline for `volume` when it is one time point of several.
    pub fn of(
        (volume, histogram): (&Arc<Volume>, &Histogram),
        paths: Vec<PathBuf>,
        series_uid: Option<String>,
    ) -> Option<Timeline> {
        let time = volume.time();
        (time.count > 1).then(|| Timeline {
            paths,
            series_uid,
            count: time.count,
            current: time.index,
            playing: false,
            looping: true,
            fps: 10.0,
            times_s: time.times_s.clone(),
            shown_at: Instant::now(),
            loaded: vec![(time.index, (volume.clone(), histogram.clone()))],
            pending: None,
        })
    }

    /// The input the time points load from, with the options to load them.
    pub fn source(
        &self,
        max_bytes: Option<u64>,
        part: crate::io::Part,
        network: &crate::io::dicomweb::NetworkOptions,
    ) -> (Vec<PathBuf>, crate::io::LoadOptions) {
        let options = crate::io::LoadOptions {
            series_uid: self.series_uid.clone(),
            max_bytes,
            part,
            network: network.clone(),
            ..Default::default()
        };
        (self.paths.clone(), options)
    }

    /// How many time points of this size fit the budget (at least two).
    fn capacity(&self) -> usize {
        let bytes = self.loaded.first().map_or(1, |(_, (v, _))| v.voxels().as_bytes().len().max(1));
        (BUDGET_BYTES / bytes).clamp(2, self.count)
    }

    fn loaded(&self, t: usize) -> Option<Shown> {
        self.loaded.iter().find(|(i, _)| *i == t).map(|(_, shown)| shown.clone())
    }

    /// The time point after `t` in playback (`None` at the end without loop).
    fn after(&self, t: usize) -> Option<usize> {
        match t + 1 {
            n if n < self.count => Some(n),
            _ if self.looping => Some(0),
            _ => None,
        }
    }

    /// The time point's label: its number and, where known, its time.
    pub fn label(&self) -> String {
        let time = self.times_s.as_ref().and_then(|t| t.get(self.current));
        match time {
            Some(s) => format!("{} of {}, {s:.3} s", self.current + 1, self.count),
            None => format!("{} of {}", self.current + 1, self.count),
        }
    }

    /// Marks `t` as just shown, keeping the most recent within the capacity.
    fn keep(&mut self, t: usize, shown: Shown) {
        self.loaded.retain(|(i, _)| *i != t);
        self.loaded.push((t, shown));
        let capacity = self.capacity();
        if self.loaded.len() > capacity {
            self.loaded.drain(..self.loaded.len() - capacity);
        }
    }
}

/// Shows time point `t`: at once when loaded, else once its load is done.
pub fn go_to(app: &mut Viewer, t: usize) {
    let Some(timeline) = &mut app.timeline else { return };
    let t = t.min(timeline.count - 1);
    match timeline.loaded(t) {
        Some(shown) => show(app, t, shown),
        None => {
            timeline.current = t;
            load(app, t);
        }
    }
}

/// Makes a loaded time point the shown volume; the views ask again, keeping
/// what they show until the new images arrive.
fn show(app: &mut Viewer, t: usize, (volume, histogram): Shown) {
    let Some(timeline) = &mut app.timeline else { return };
    timeline.current = t;
    timeline.shown_at = Instant::now();
    timeline.keep(t, (volume.clone(), histogram.clone()));
    app.study.histogram = Some(histogram);
    app.study.volume = Some(volume.clone());
    // A 4D store's time points are drawn from the level loaded.
    app.study.finer = None;
    app.link.send_volume(volume, None);
    app.link.forget_requests();
    if app.timeline.as_ref().is_some_and(|t| t.playing) {
        // Playback draws at the interactive settings, shadows kept.
        app.touch();
    }
    prefetch(app);
}

/// Starts loading `t` unless it is being loaded.
fn load(app: &mut Viewer, t: usize) {
    let Some(timeline) = &mut app.timeline else { return };
    if timeline.pending.as_ref().is_some_and(|(p, _)| *p == t) {
        return;
    }
    let wake = app.wake.clone();
    let request = super::loader::Request {
        paths: timeline.paths.clone(),
        series_uid: timeline.series_uid.clone(),
        time_point: Some(t),
        part: app.part,
    };
    timeline.pending = Some((t, Loading::start(request, app.max_memory, app.network.clone(), move || wake())));
}

/// Loads the time point playback will show next, if it is not loaded.
fn prefetch(app: &mut Viewer) {
    let Some(timeline) = &app.timeline else { return };
    if let Some(next) = timeline.after(timeline.current)
        && timeline.loaded(next).is_none()
        && timeline.pending.is_none()
    {
        load(app, next);
    }
}

/// Collects a finished load and advances playback when its time has come.
pub fn poll(app: &mut Viewer, ctx: &egui::Context) {
    let finished = app.timeline.as_mut().and_then(|timeline| {
        let result = timeline.pending.as_ref()?.1.poll()?;
        timeline.pending.take().map(|(t, _)| (t, result))
    });
    match finished {
        Some((t, Ok(Loaded { volume, histogram, .. }))) => collect(app, t, (Arc::new(volume), histogram)),
        Some((_, Err(e))) => {
            if let Some(timeline) = &mut app.timeline {
                timeline.playing = false;
                // Back on the time point still shown (the most recent kept).
                if let Some((shown, _)) = timeline.loaded.last() {
                    timeline.current = *shown;
                }
            }
            app.ui.error = Some(e.to_string());
        }
        None => {}
    }
    let Some(timeline) = &mut app.timeline else { return };
    if !timeline.playing {
        return;
    }
    let interval = Duration::from_secs_f32(1.0 / timeline.fps.clamp(0.5, 60.0));
    let Some(next) = timeline.after(timeline.current) else {
        timeline.playing = false;
        return;
    };
    let waited = timeline.shown_at.elapsed();
    if waited >= interval && timeline.loaded(timeline.current).is_some() {
        go_to(app, next);
    } else {
        ctx.request_repaint_after(interval.saturating_sub(waited).max(Duration::from_millis(10)));
    }
}

/// A loaded time point: shown if it is the one asked for, else kept for
/// later (the shown one staying the most recent).
fn collect(app: &mut Viewer, t: usize, shown: Shown) {
    let Some(timeline) = &mut app.timeline else { return };
    if t == timeline.current {
        return show(app, t, shown);
    }
    timeline.keep(t, shown);
    let current = timeline.current;
    if let Some(v) = timeline.loaded(current) {
        timeline.keep(current, v);
    }
}

/// `,` and `.` step a time point back and forward (not while typing).
pub fn keys(app: &mut Viewer, ctx: &egui::Context) {
    let Some(timeline) = &app.timeline else { return };
    if ctx.egui_wants_keyboard_input() {
        return;
    }
    let (back, forward) = ctx.input(|i| (i.key_pressed(egui::Key::Comma), i.key_pressed(egui::Key::Period)));
    let (t, n) = (timeline.current, timeline.count);
    if back {
        go_to(app, (t + n - 1) % n);
    } else if forward {
        go_to(app, (t + 1) % n);
    }
}

/// The timeline panel under the views.
pub fn timeline_ui(app: &mut Viewer, ui: &mut egui::Ui) {
    let Some(timeline) = &mut app.timeline else { return };
    let mut chosen = None;
    egui::Panel::bottom("timeline").show(ui, |ui| {
        ui.horizontal(|ui| {
            let play = if timeline.playing { "Pause" } else { "Play" };
            if ui.button(play).clicked() {
                timeline.playing = !timeline.playing;
                timeline.shown_at = Instant::now();
            }
            let mut t = timeline.current;
            ui.spacing_mut().slider_width = 320.0;
            let slider = egui::Slider::new(&mut t, 0..=timeline.count - 1).text("time point").integer();
            if ui.add(slider).changed() {
                chosen = Some(t);
            }
            ui.label(timeline.label());
            ui.checkbox(&mut timeline.looping, "loop");
            ui.add(egui::DragValue::new(&mut timeline.fps).range(0.5..=60.0).speed(0.1).suffix(" fps"));
            if timeline.pending.is_some() {
                ui.spinner();
            }
            ui.label(egui::RichText::new(", and . step").weak());
        });
    });
    if let Some(t) = chosen {
        go_to(app, t);
    }
}
