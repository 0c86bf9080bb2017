//! The viewer's own widgets: the light sphere (the paper's hemisphere,
//! widened to lights behind the volume) and the transfer-function editor
//! over the histogram.

use crate::geometry::Light;
use crate::transfer::{ColourPoint, OpacityPoint, TransferFunction};
use crate::volume::{Histogram, ValueRange};
use egui::{Color32, Pos2, Rect, Sense, Stroke, Vec2};
use std::f64::consts::PI;

/// Where the light's point sits on the unit disc (y up): the sphere of
/// directions mapped by angle from the eye — the distance from the centre
/// is the tilt over 180°, so the inner half is the hemisphere facing the
/// viewer, the ring at ½ the view plane, the rim straight behind.
pub fn light_disc_point(light: &Light) -> (f64, f64) {
    let r = (light.tilt_rad / PI).clamp(0.0, 1.0);
    (r * light.rotation_rad.cos(), r * light.rotation_rad.sin())
}

/// The light for a point on the unit disc (y up), [`light_disc_point`]'s inverse.
pub fn set_light_from_disc(light: &mut Light, x: f64, y: f64) {
    let r = x.hypot(y).min(1.0);
    light.tilt_rad = r * PI;
    if r > 1e-6 {
        light.rotation_rad = y.atan2(x).rem_euclid(std::f64::consts::TAU);
    }
}

/// The sphere of light directions seen from the viewer: the centre is the
/// light at the eye, the inner disc the lights in front of the volume, the
/// darker ring around it the lights behind it (back and rim light), the rim
/// straight behind; drag the point to move the light, across the view
/// plane too.
pub fn light_widget_ui(ui: &mut egui::Ui, light: &mut Light, size: f32) -> egui::Response {
    let (rect, mut response) = ui.allocate_exact_size(Vec2::splat(size), Sense::click_and_drag());
    response.widget_info(|| egui::WidgetInfo::labeled(egui::Role::Slider, true, "Light direction"));
    let centre = rect.center();
    let radius = size / 2.0 - 6.0;
    if let Some(pos) = response.interact_pointer_pos()
        && (response.dragged() || response.clicked())
    {
        let d = (pos - centre) / radius;
        set_light_from_disc(light, d.x as f64, -d.y as f64);
        response.mark_changed();
    }
    let painter = ui.painter_at(rect);
    painter.circle_filled(centre, radius, Color32::from_gray(22));
    painter.circle_filled(centre, radius * 0.5, Color32::from_gray(40));
    painter.circle_stroke(centre, radius, Stroke::new(1.0, Color32::from_gray(90)));
    painter.circle_stroke(centre, radius * 0.5, Stroke::new(1.0, Color32::from_gray(120)));
    let axis = Stroke::new(1.0, Color32::from_gray(60));
    painter.line_segment([centre - Vec2::X * radius, centre + Vec2::X * radius], axis);
    painter.line_segment([centre - Vec2::Y * radius, centre + Vec2::Y * radius], axis);
    let (x, y) = light_disc_point(light);
    let p = centre + Vec2::new(x as f32, -y as f32) * radius;
    let behind = light.tilt_rad > std::f64::consts::FRAC_PI_2;
    let colour = if behind { Color32::from_rgb(120, 170, 255) } else { Color32::from_rgb(255, 220, 100) };
    painter.line_segment([centre, p], Stroke::new(1.5, colour));
    painter.circle_filled(p, 6.0, colour);
    response
}

/// What the editor changed this frame.
#[derive(Default)]
pub struct EditorState {
    /// The colour point selected for the colour picker.
    pub selected_colour: Option<usize>,
}

fn value_to_x(rect: Rect, range: ValueRange, v: f64) -> f32 {
    rect.left() + ((v - range.min) / range.width().max(1e-12)) as f32 * rect.width()
}

fn x_to_value(rect: Rect, range: ValueRange, x: f32) -> f64 {
    range.min + ((x - rect.left()) / rect.width()).clamp(0.0, 1.0) as f64 * range.width()
}

/// The transfer-function editor: the histogram (log counts) behind the
/// opacity curve; drag points, double-click to add one, right-click to
/// remove; the colour strip below, its points picked and recoloured.
/// Returns whether `tf` changed.
pub fn transfer_editor_ui(
    ui: &mut egui::Ui,
    tf: &mut TransferFunction,
    histogram: Option<&Histogram>,
    range: ValueRange,
    state: &mut EditorState,
) -> bool {
    let width = ui.available_width().max(120.0);
    let (rect, response) = ui.allocate_exact_size(Vec2::new(width, 120.0), Sense::click());
    let painter = ui.painter_at(rect);
    painter.rect_filled(rect, 2.0, Color32::from_gray(25));
    if let Some(h) = histogram {
        draw_histogram(&painter, rect, h);
    }
    let mut opacity: Vec<OpacityPoint> = tf.opacity_points().to_vec();
    let mut colour: Vec<ColourPoint> = tf.colour_points().to_vec();
    let mut changed = opacity_points_ui(ui, &painter, &response, rect, range, &mut opacity);
    changed |= colour_strip_ui(ui, width, range, tf, &mut colour, state);
    if let Some(i) = state.selected_colour
        && let Some(p) = colour.get_mut(i)
    {
        ui.horizontal(|ui| {
            ui.label(format!("colour at {:.0}", p.value));
            let mut rgb = p.rgb.map(|c| c as f32);
            if ui.color_edit_button_rgb(&mut rgb).changed() {
                p.rgb = rgb.map(|c| c as f64);
                changed = true;
            }
        });
    }
    ui.small("drag points · double-click adds · right-click removes");
    if changed {
        let gradient = tf.gradient_opacity_points().to_vec();
        *tf = TransferFunction::new(colour, opacity).with_gradient_opacity(gradient);
    }
    changed
}

/// The histogram's log counts as grey bars filling `rect`.
fn draw_histogram(painter: &egui::Painter, rect: Rect, h: &Histogram) {
    let max = h.counts.iter().map(|&c| ((c + 1) as f64).ln()).fold(0.0, f64::max).max(1e-9);
    let n = h.counts.len() as f32;
    for (i, &c) in h.counts.iter().enumerate() {
        let height = (((c + 1) as f64).ln() / max) as f32 * rect.height();
        let x0 = rect.left() + i as f32 / n * rect.width();
        let x1 = rect.left() + (i + 1) as f32 / n * rect.width();
        painter.rect_filled(
            Rect::from_min_max(Pos2::new(x0, rect.bottom() - height), Pos2::new(x1.max(x0 + 1.0), rect.bottom())),
            0.0,
            Color32::from_gray(60),
        );
    }
}

/// The opacity curve over `rect`: its points dragged, added with a
/// double-click on the area (`response`), removed with a right-click (two
/// stay). Returns whether a point changed.
fn opacity_points_ui(
    ui: &egui::Ui,
    painter: &egui::Painter,
    response: &egui::Response,
    rect: Rect,
    range: ValueRange,
    opacity: &mut Vec<OpacityPoint>,
) -> bool {
    let to_screen = |p: &OpacityPoint| {
        Pos2::new(value_to_x(rect, range, p.value), rect.bottom() - p.alpha.clamp(0.0, 1.0) as f32 * rect.height())
    };
    let mut changed = false;
    let line: Vec<Pos2> = opacity.iter().map(to_screen).collect();
    painter.add(egui::Shape::line(line, Stroke::new(1.5, Color32::from_rgb(230, 230, 230))));
    let mut remove = None;
    for (i, p) in opacity.iter_mut().enumerate() {
        let pos = to_screen(p);
        let handle = ui.interact(
            Rect::from_center_size(pos, Vec2::splat(12.0)),
            egui::Id::unique(("penumbra-opacity-point", i)),
            Sense::click_and_drag(),
        );
        if handle.dragged()
            && let Some(m) = handle.interact_pointer_pos()
        {
            p.value = x_to_value(rect, range, m.x);
            p.alpha = ((rect.bottom() - m.y) / rect.height()).clamp(0.0, 1.0) as f64;
            changed = true;
        }
        if handle.secondary_clicked() {
            remove = Some(i);
        }
        painter.circle_filled(pos, if handle.hovered() { 6.0 } else { 4.5 }, Color32::WHITE);
    }
    if let Some(i) = remove
        && opacity.len() > 2
    {
        opacity.remove(i);
        changed = true;
    }
    if response.double_clicked()
        && let Some(m) = response.interact_pointer_pos()
    {
        let alpha = ((rect.bottom() - m.y) / rect.height()).clamp(0.0, 1.0) as f64;
        opacity.push(OpacityPoint::new(x_to_value(rect, range, m.x), alpha));
        changed = true;
    }
    changed
}

/// The colour strip under the curve: `tf`'s colours, its colour points
/// dragged, picked (for the colour picker), added with a double-click,
/// removed with a right-click (one stays). Returns whether a point changed.
fn colour_strip_ui(
    ui: &mut egui::Ui,
    width: f32,
    range: ValueRange,
    tf: &TransferFunction,
    colour: &mut Vec<ColourPoint>,
    state: &mut EditorState,
) -> bool {
    let (strip, strip_response) = ui.allocate_exact_size(Vec2::new(width, 18.0), Sense::click());
    let steps = 128;
    for i in 0..steps {
        let v = range.min + (i as f64 + 0.5) / steps as f64 * range.width();
        let [r, g, b, _] = tf.evaluate(v);
        let x0 = strip.left() + i as f32 / steps as f32 * strip.width();
        let x1 = strip.left() + (i + 1) as f32 / steps as f32 * strip.width();
        let c = Color32::from_rgb((r * 255.0) as u8, (g * 255.0) as u8, (b * 255.0) as u8);
        ui.painter().rect_filled(
            Rect::from_min_max(Pos2::new(x0, strip.top()), Pos2::new(x1 + 0.5, strip.bottom())),
            0.0,
            c,
        );
    }
    let mut changed = false;
    let mut remove = None;
    for (i, p) in colour.iter_mut().enumerate() {
        let x = value_to_x(strip, range, p.value);
        let handle = ui.interact(
            Rect::from_center_size(Pos2::new(x, strip.center().y), Vec2::new(10.0, 18.0)),
            egui::Id::unique(("penumbra-colour-point", i)),
            Sense::click_and_drag(),
        );
        if handle.dragged()
            && let Some(m) = handle.interact_pointer_pos()
        {
            p.value = x_to_value(strip, range, m.x);
            changed = true;
        }
        if handle.clicked() {
            state.selected_colour = Some(i);
        }
        if handle.secondary_clicked() {
            remove = Some(i);
        }
        let selected = state.selected_colour == Some(i);
        let stroke =
            Stroke::new(if selected { 2.5 } else { 1.5 }, if selected { Color32::YELLOW } else { Color32::BLACK });
        ui.painter().line_segment([Pos2::new(x, strip.top()), Pos2::new(x, strip.bottom())], stroke);
    }
    if let Some(i) = remove
        && colour.len() > 1
    {
        colour.remove(i);
        state.selected_colour = None;
        changed = true;
    }
    if strip_response.double_clicked()
        && let Some(m) = strip_response.interact_pointer_pos()
    {
        let v = x_to_value(strip, range, m.x);
        let [r, g, b, _] = tf.evaluate(v);
        colour.push(ColourPoint::new(v, [r, g, b]));
        changed = true;
    }
    changed
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_disc_maps_to_tilt_and_rotation_and_back() {
        let mut light = Light::default();
        set_light_from_disc(&mut light, -0.5, 0.5);
        assert!((light.rotation_rad.to_degrees() - 135.0).abs() < 1e-9);
        let (x, y) = light_disc_point(&light);
        assert!((x + 0.5).abs() < 1e-9 && (y - 0.5).abs() < 1e-9);
        assert!((light.tilt_rad.to_degrees() - 0.5f64.hypot(0.5) * 180.0).abs() < 1e-9);
        // The ring at ½ is the view plane; beyond it the light is behind.
        set_light_from_disc(&mut light, 0.0, -0.75);
        assert!((light.tilt_rad.to_degrees() - 135.0).abs() < 1e-9);
        assert!((light.rotation_rad.to_degrees() - 270.0).abs() < 1e-9);
        set_light_from_disc(&mut light, 3.0, 0.0);
        assert!((light.tilt_rad - PI).abs() < 1e-12, "the rim is straight behind");
    }
}
