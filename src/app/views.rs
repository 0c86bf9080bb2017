//! The four views: the 3D view (rotate, zoom, pan; fast frames while
//! dragging, full quality when idle) and the MPR views (crosshair, slice
//! scrolling, window/level, readout, measurement, orientation letters).

use super::{VIEW_NAMES, Viewer};
use crate::frame::FrameParams;
use crate::mpr::{ResliceRequest, Slab, SliceGeometry, annotate, colourize, plane_outline, value_at};
use egui::{Align2, Color32, FontId, Pos2, Rect, Sense, Stroke, Vec2};
use std::path::PathBuf;

/// Largest MPR image side, in pixels.
const MAX_SLICE_PIXELS: f32 = 1024.0;
/// Frame-time budgets: while dragging, and for the full-quality frame when idle.
const INTERACTIVE_BUDGET_MS: f64 = 150.0;
const IDLE_BUDGET_MS: f64 = 2500.0;

/// The fraction of the view's pixels (per axis) a frame can afford: the last
/// frames' cost per megapixel predicts this one's. While dragging, the slices
/// are twice as far apart as well; never under an eighth, and at most half
/// while dragging.
fn affordable_scale(cost_ms_per_mpix: Option<f64>, full_mpix: f64, interactive: bool) -> f32 {
    let (budget, top) = if interactive { (INTERACTIVE_BUDGET_MS, 0.5) } else { (IDLE_BUDGET_MS, 1.0) };
    match cost_ms_per_mpix {
        Some(cost) if cost > 0.0 => ((budget / (cost * full_mpix)).sqrt() as f32).clamp(0.125, top),
        // Unknown cost: a quick first frame measures it.
        _ => 0.25,
    }
}

pub fn central_ui(app: &mut Viewer, ui: &mut egui::Ui) {
    egui::CentralPanel::default().show(ui, |ui| {
        let full = ui.available_rect_before_wrap();
        let rects: Vec<(usize, Rect)> = match app.settings.maximised {
            Some(i) => vec![(i.min(3), full)],
            None => {
                let half = full.size() / 2.0;
                (0..4)
                    .map(|i| {
                        let min = full.min + Vec2::new((i % 2) as f32 * half.x, (i / 2) as f32 * half.y);
                        (i, Rect::from_min_size(min, half).shrink(2.0))
                    })
                    .collect()
            }
        };
        for (i, rect) in rects {
            let response = if i == 0 { view_3d_ui(app, ui, rect) } else { slice_view_ui(app, ui, rect, i - 1) };
            if response.double_clicked() {
                app.settings.maximised = if app.settings.maximised.is_some() { None } else { Some(i) };
            }
            ui.painter().text(
                rect.left_top() + Vec2::new(6.0, 4.0),
                Align2::LEFT_TOP,
                VIEW_NAMES[i],
                FontId::proportional(13.0),
                Color32::from_gray(170),
            );
        }
    });
}

fn pixels(ui: &egui::Ui, rect: Rect, scale: f32) -> (u32, u32) {
    let ppp = ui.ctx().pixels_per_point();
    let w = (rect.width() * ppp * scale).round().clamp(16.0, 4096.0) as u32;
    let h = (rect.height() * ppp * scale).round().clamp(16.0, 4096.0) as u32;
    (w, h)
}

fn view_3d_ui(app: &mut Viewer, ui: &mut egui::Ui, rect: Rect) -> egui::Response {
    let response = ui.interact(rect, egui::Id::unique("penumbra-3d-view"), Sense::click_and_drag());
    response.widget_info(|| egui::WidgetInfo::labeled(egui::Role::Canvas, true, "3D view"));
    let before = app.study.params.camera;
    turn_camera(&mut app.study.params.camera, ui, &response, rect);
    if app.study.params.camera != before || response.dragged() {
        app.touch();
    }
    request_frame(app, ui, rect);
    let painter = ui.painter_at(rect);
    painter.rect_filled(rect, 0.0, Color32::BLACK);
    if let Some(t) = &app.link.texture_3d {
        painter.image(t.id(), rect, Rect::from_min_max(Pos2::ZERO, Pos2::new(1.0, 1.0)), Color32::WHITE);
    }
    outline_slice_planes(app, &painter, rect);
    response
}

/// Left-drag rotates, right-drag and the wheel zoom, middle-drag pans.
fn turn_camera(camera: &mut crate::geometry::Camera, ui: &egui::Ui, response: &egui::Response, rect: Rect) {
    if response.dragged_by(egui::PointerButton::Primary) {
        let d = response.drag_delta();
        camera.azimuth_rad -= d.x as f64 * 0.01;
        camera.elevation_rad = (camera.elevation_rad + d.y as f64 * 0.01).clamp(-1.55, 1.55);
    }
    if response.dragged_by(egui::PointerButton::Secondary) {
        camera.zoom = (camera.zoom * (-(response.drag_delta().y as f64) * 0.01).exp()).clamp(0.1, 20.0);
    }
    if response.dragged_by(egui::PointerButton::Middle) {
        let d = response.drag_delta() / rect.height();
        camera.pan += glam::DVec2::new(d.x as f64, -(d.y as f64));
    }
    if response.hovered() {
        let scroll = ui.input(|i| i.smooth_scroll_delta.y);
        if scroll != 0.0 {
            camera.zoom = (camera.zoom * (scroll as f64 * 0.002).exp()).clamp(0.1, 20.0);
        }
    }
}

/// Asks for the frame the 3D view needs: sized to the frame budget, and
/// with the slices twice as far apart while the user drags.
fn request_frame(app: &mut Viewer, ui: &egui::Ui, rect: Rect) {
    let interactive = app.interacting();
    let (fw, fh) = pixels(ui, rect, 1.0);
    let cost = app.link.frame_cost[interactive as usize];
    // A screenshot run (`view --screenshot`) waits for full quality.
    let scale =
        if app.wants_full_quality() { 1.0 } else { affordable_scale(cost, fw as f64 * fh as f64 / 1e6, interactive) };
    let (w, h) = pixels(ui, rect, scale);
    let mut params = app.study.params;
    params.width = w;
    params.height = h;
    if interactive {
        let min = app.study.min_spacing_mm();
        params.slice_spacing_mm = Some(params.slice_spacing_mm.unwrap_or(0.5 * min) * 2.0);
    }
    if app.study.volume.is_some() {
        app.link.request_frame(params, interactive, scale);
    }
}

/// The three slice planes, outlined where they cut the volume.
fn outline_slice_planes(app: &Viewer, painter: &egui::Painter, rect: Rect) {
    let (Some(v), Some(p)) = (&app.study.volume, app.link.requested_frame_params()) else { return };
    // The view alone: a whole plan (slices, kernels) is not needed to draw lines.
    let shown = crate::frame::FramePlan::view_of(&crate::frame::VolumeGeometry::of(v), &p);
    let colours = [Color32::from_rgb(90, 160, 255), Color32::from_rgb(110, 220, 120), Color32::from_rgb(255, 140, 90)];
    for (view, colour) in colours.into_iter().enumerate() {
        let o = app.study.orientation(view);
        let outline = plane_outline(app.study.cursor.point_mm, o.normal(), v.dims(), v.world_from_index());
        let points: Vec<Pos2> = outline
            .iter()
            .map(|q| {
                let px = shown.pixel_of(shown.view_from_world.transform_point3(*q));
                rect.min
                    + Vec2::new(
                        px.x as f32 / p.width as f32 * rect.width(),
                        px.y as f32 / p.height as f32 * rect.height(),
                    )
            })
            .collect();
        if points.len() >= 3 {
            painter.add(egui::Shape::closed_line(points, Stroke::new(1.0, colour.gamma_multiply(0.8))));
        }
    }
}

fn slab(app: &Viewer) -> Option<Slab> {
    (app.settings.slab_mm > 0.0).then_some(Slab { thickness_mm: app.settings.slab_mm, mode: app.settings.slab_mode })
}

/// Where a slice view's image lies on screen: slice pixels to points and back.
struct SliceScreen {
    rect: Rect,
    geometry: SliceGeometry,
}

impl SliceScreen {
    fn point(&self, (x, y): (f64, f64)) -> Pos2 {
        let g = &self.geometry;
        self.rect.min
            + Vec2::new(x as f32 / g.width as f32 * self.rect.width(), y as f32 / g.height as f32 * self.rect.height())
    }

    fn pixel(&self, p: Pos2) -> (f64, f64) {
        let (d, g) = (p - self.rect.min, &self.geometry);
        (
            d.x as f64 / self.rect.width() as f64 * g.width as f64,
            d.y as f64 / self.rect.height() as f64 * g.height as f64,
        )
    }
}

fn slice_view_ui(app: &mut Viewer, ui: &mut egui::Ui, rect: Rect, view: usize) -> egui::Response {
    let response = ui.interact(rect, egui::Id::unique(("penumbra-slice-view", view)), Sense::click_and_drag());
    response
        .widget_info(|| egui::WidgetInfo::labeled(egui::Role::Canvas, true, format!("{} view", VIEW_NAMES[view + 1])));
    let painter = ui.painter_at(rect);
    painter.rect_filled(rect, 0.0, Color32::BLACK);
    let Some(v) = app.study.volume.clone() else { return response };
    let scale = (MAX_SLICE_PIXELS / rect.width().max(rect.height())).min(ui.ctx().pixels_per_point());
    let size = ((rect.width() * scale).max(16.0) as u32, (rect.height() * scale).max(16.0) as u32);
    let geometry_now =
        |app: &Viewer| app.study.cursor.view(app.study.orientation(view), v.dims(), v.world_from_index(), size);
    if response.hovered() {
        app.ui.active_view = view + 1;
    }
    slice_interaction(app, ui, &response, &SliceScreen { rect, geometry: geometry_now(app) }, view);
    let screen = SliceScreen { rect, geometry: geometry_now(app) };
    // Ask for the slice when its plane, slab or clipping changed.
    let request = ResliceRequest { geometry: screen.geometry, slab: slab(app), clipping: app.study.params.clipping };
    app.link.request_slice(view, request);
    draw_slice_texture(app, ui, &painter, rect, view);
    draw_slice_overlay(&painter, &screen, app.study.cursor.in_view(&screen.geometry));
    if let Some(pos) = response.hover_pos() {
        let (x, y) = screen.pixel(pos);
        let p = screen.geometry.patient_at(x, y);
        app.ui.hover_readout = Some(match value_at(&v, p) {
            Some(value) => format!("({:.1}, {:.1}, {:.1}) mm  {value:.1} {}", p.x, p.y, p.z, v.unit().symbol()),
            None => format!("({:.1}, {:.1}, {:.1}) mm  outside", p.x, p.y, p.z),
        });
    }
    draw_measurement(&app.study.measure, &painter, &screen);
    response
}

/// Click: the crosshair (shift-click: a measurement point); drag: the
/// crosshair (ctrl-drag on the oblique view turns its plane); right-drag:
/// window and level; wheel: one voxel layer per notch.
fn slice_interaction(app: &mut Viewer, ui: &egui::Ui, response: &egui::Response, screen: &SliceScreen, view: usize) {
    let study = &mut app.study;
    let geometry = &screen.geometry;
    if response.clicked()
        && let Some(pos) = response.interact_pointer_pos()
    {
        let (x, y) = screen.pixel(pos);
        if ui.input(|i| i.modifiers.shift) {
            if study.measure.len() >= 2 {
                study.measure.clear();
            }
            study.measure.push(geometry.patient_at(x, y));
        } else {
            study.cursor.click(geometry, x, y);
        }
    }
    let ctrl = ui.input(|i| i.modifiers.command);
    if let (true, Some(normal)) =
        (response.dragged_by(egui::PointerButton::Primary) && ctrl && view == 2, study.oblique)
    {
        let d = response.drag_delta();
        let turn = glam::DQuat::from_axis_angle(geometry.down, d.x as f64 * 0.01)
            * glam::DQuat::from_axis_angle(geometry.right, -d.y as f64 * 0.01);
        study.oblique = Some((turn * normal).normalize());
    } else if response.dragged_by(egui::PointerButton::Primary)
        && let Some(pos) = response.interact_pointer_pos()
    {
        let (x, y) = screen.pixel(pos);
        study.cursor.click(geometry, x, y);
    }
    let Some(v) = study.volume.clone() else { return };
    if response.dragged_by(egui::PointerButton::Secondary) {
        let d = response.drag_delta();
        let k = (v.value_range().width() / 1000.0).max(0.01);
        study.window.width = (study.window.width + d.x as f64 * k).max(1.0);
        study.window.centre -= d.y as f64 * k;
    }
    if response.hovered() {
        // One voxel layer per wheel notch (or per trackpad event).
        let notches: f64 = ui.input(|i| {
            i.events
                .iter()
                .filter_map(|e| match e {
                    egui::Event::MouseWheel { delta, .. } if delta.y != 0.0 => Some(delta.y.signum() as f64),
                    _ => None,
                })
                .sum()
        });
        if notches != 0.0 {
            study.cursor.scroll(geometry, notches, v.world_from_index());
        }
    }
}

/// The view's slice, coloured again when the colouring changed.
fn draw_slice_texture(app: &mut Viewer, ui: &egui::Ui, painter: &egui::Painter, rect: Rect, view: usize) {
    let key = app.study.colouring_key(app.settings.slice_colours);
    let s = &app.link.slices[view];
    let stale = s.values.is_some() && (s.texture.is_none() || s.texture_colouring != Some(key));
    let colouring = stale.then(|| app.colouring());
    let s = &mut app.link.slices[view];
    let Some(values) = &s.values else { return };
    if let Some(colouring) = colouring {
        let img = super::to_color_image(&colourize(values, &colouring));
        s.texture = Some(ui.ctx().load_texture(format!("slice{view}"), img, egui::TextureOptions::LINEAR));
        s.texture_colouring = Some(key);
    }
    if let Some(t) = &s.texture {
        painter.image(t.id(), rect, Rect::from_min_max(Pos2::ZERO, Pos2::new(1.0, 1.0)), Color32::WHITE);
    }
}

/// The crosshair at `cursor` (slice pixels), the orientation letters and a scale bar.
fn draw_slice_overlay(painter: &egui::Painter, screen: &SliceScreen, cursor: (f64, f64)) {
    let (rect, geometry) = (screen.rect, &screen.geometry);
    let c = screen.point(cursor);
    let stroke = Stroke::new(1.0, Color32::from_rgba_unmultiplied(255, 210, 60, 160));
    painter.line_segment([Pos2::new(rect.left(), c.y), Pos2::new(rect.right(), c.y)], stroke);
    painter.line_segment([Pos2::new(c.x, rect.top()), Pos2::new(c.x, rect.bottom())], stroke);
    let l = geometry.letters();
    let font = FontId::proportional(15.0);
    let letter = Color32::from_rgb(255, 220, 80);
    painter.text(Pos2::new(rect.left() + 6.0, rect.center().y), Align2::LEFT_CENTER, &l.left, font.clone(), letter);
    painter.text(Pos2::new(rect.right() - 6.0, rect.center().y), Align2::RIGHT_CENTER, &l.right, font.clone(), letter);
    painter.text(Pos2::new(rect.center().x, rect.top() + 4.0), Align2::CENTER_TOP, &l.top, font.clone(), letter);
    painter.text(Pos2::new(rect.center().x, rect.bottom() - 4.0), Align2::CENTER_BOTTOM, &l.bottom, font, letter);
    // A scale bar: a round length of at most a quarter of the view.
    let mm_per_point = geometry.pixel_mm * geometry.width as f64 / rect.width() as f64;
    let bar_mm = crate::mpr::scale_bar_mm(rect.width() as f64 / 4.0 * mm_per_point);
    if bar_mm > 0.0 {
        let len = (bar_mm / mm_per_point) as f32;
        let y = rect.bottom() - 22.0;
        let x1 = rect.right() - 12.0;
        let bar = Stroke::new(2.0, letter);
        painter.line_segment([Pos2::new(x1 - len, y), Pos2::new(x1, y)], bar);
        painter.line_segment([Pos2::new(x1 - len, y - 4.0), Pos2::new(x1 - len, y)], bar);
        painter.line_segment([Pos2::new(x1, y - 4.0), Pos2::new(x1, y)], bar);
        let label = if bar_mm >= 1.0 { format!("{bar_mm:.0} mm") } else { format!("{bar_mm} mm") };
        painter.text(Pos2::new(x1, y + 3.0), Align2::RIGHT_TOP, label, FontId::proportional(12.0), letter);
    }
}

/// The measurement's points and, with two, the distance between them.
fn draw_measurement(measure: &[glam::DVec3], painter: &egui::Painter, screen: &SliceScreen) {
    let green = Color32::from_rgb(120, 255, 160);
    let marks: Vec<Pos2> = measure.iter().map(|p| screen.point(screen.geometry.pixel_of(*p))).collect();
    for m in &marks {
        painter.circle_stroke(*m, 4.0, Stroke::new(1.5, green));
    }
    if let (&[a, b], [pa, pb]) = (&marks[..], measure) {
        painter.line_segment([a, b], Stroke::new(1.5, green));
        let d = crate::mpr::distance_mm(*pa, *pb);
        painter.text(
            b + Vec2::new(6.0, -6.0),
            Align2::LEFT_BOTTOM,
            format!("{d:.1} mm"),
            FontId::proportional(13.0),
            green,
        );
    }
}

/// A fresh file name in the export folder (never an existing file).
/// A new file in the export folder, `penumbra-<what>-<time>[-n].<ext>`.
pub fn export_path(app: &Viewer, what: &str, ext: &str) -> PathBuf {
    let dir = PathBuf::from(&app.settings.export_dir);
    let stamp = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs());
    let mut n = 0;
    loop {
        let name = if n == 0 {
            format!("penumbra-{what}-{stamp}.{ext}")
        } else {
            format!("penumbra-{what}-{stamp}-{n}.{ext}")
        };
        let path = dir.join(name);
        if !path.exists() {
            return path;
        }
        n += 1;
    }
}

/// The 3D view's frame as an export draws it: at the view's full
/// resolution (not the frame budget's), times the screenshot scale, the
/// slices as far apart as when idle.
pub fn export_frame_params(app: &Viewer) -> Option<FrameParams> {
    let mut params = app.link.requested_frame_params()?;
    let budget = app.link.frame_scale.clamp(0.05, 1.0);
    let scale = app.settings.screenshot_scale.max(1) as f32;
    let size = |n: u32| ((n as f32 / budget).round() * scale).max(1.0) as u32;
    (params.width, params.height) = (size(params.width), size(params.height));
    params.slice_spacing_mm = app.study.params.slice_spacing_mm;
    Some(params)
}

/// Renders view `i` offscreen at the chosen scale (not upscaled) and saves it.
pub fn export_view(app: &mut Viewer, i: usize) {
    let scale = app.settings.screenshot_scale.max(1);
    let path = export_path(app, &VIEW_NAMES[i].to_ascii_lowercase(), "png");
    if i == 0 {
        let Some(params) = export_frame_params(app) else { return };
        app.link.export_frame(params, path);
        return;
    }
    let (Some(v), Some(g)) = (app.study.volume.clone(), app.link.slices[i - 1].geometry) else { return };
    let geometry =
        SliceGeometry { width: g.width * scale, height: g.height * scale, pixel_mm: g.pixel_mm / scale as f64, ..g };
    let request = ResliceRequest { geometry, slab: slab(app), clipping: app.study.params.clipping };
    let mut img = colourize(&crate::mpr::reslice(&v, &request), &app.colouring());
    annotate(&mut img, &geometry);
    let result = crate::io::write_atomically(&path, false, |out| {
        img.write_to(out, image::ImageFormat::Png).map_err(std::io::Error::other)
    });
    app.ui.notes.push(match result {
        Ok(()) => format!("saved {}", path.display()),
        Err(e) => format!("{}: {e}", path.display()),
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_are_sized_to_their_budget() {
        // 4000 ms per megapixel, a 1-megapixel view: idle frames get
        // √(2500 / 4000) of each axis, drags √(150 / 4000) (at most ½).
        assert!((affordable_scale(Some(4000.0), 1.0, false) - 0.790_569).abs() < 1e-4);
        assert!((affordable_scale(Some(4000.0), 1.0, true) - 0.193_649).abs() < 1e-4);
        assert_eq!(affordable_scale(Some(10.0), 1.0, false), 1.0, "a fast GPU draws full resolution");
        assert_eq!(affordable_scale(Some(10.0), 1.0, true), 0.5);
        assert_eq!(affordable_scale(Some(1e7), 1.0, true), 0.125, "never below an eighth");
        assert_eq!(affordable_scale(None, 1.0, false), 0.25, "a quick first frame measures the cost");
    }
}
