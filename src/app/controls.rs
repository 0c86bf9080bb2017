//! The viewer's panels: the menu bar, the status bar, the control panel
//! (volume, presets, rendering, light, transfer function, slices, clipping,
//! export) and the dialogs (help, series picker, errors).

use super::widgets::{light_widget_ui, transfer_editor_ui};
use super::{VIEW_NAMES, Viewer, preset_files};
use crate::frame::Mode;
use crate::geometry::{ClipPlane, CropBox, CropSpace, LightFrame, MAX_CLIP_PLANES};
use crate::mpr::SlabMode;
use crate::preset::{Preset, PresetModality};
use crate::render::BackendChoice;
use egui::RichText;
use std::path::PathBuf;

pub fn top_bar_ui(app: &mut Viewer, ui: &mut egui::Ui) {
    egui::Panel::top("menu").show(ui, |ui| {
        ui.horizontal(|ui| {
            ui.menu_button("File", |ui| {
                if ui.button("Open file…").clicked() {
                    ui.close();
                    if let Some(files) = rfd::FileDialog::new().pick_files() {
                        app.open(files, None);
                    }
                }
                if ui.button("Open DICOM folder…").clicked() {
                    ui.close();
                    if let Some(dir) = rfd::FileDialog::new().pick_folder() {
                        app.open(vec![dir], None);
                    }
                }
                if ui.button("Open from PACS…").clicked() {
                    ui.close();
                    app.pacs.show(&app.settings.pacs);
                }
                if ui.button("Built-in phantom").clicked() {
                    ui.close();
                    let kind = crate::phantom::PhantomKind::ShadowScene;
                    app.set_volume(
                        super::loader::Loaded::new(kind.generate([96, 96, 96])),
                        "phantom: shadow scene".into(),
                    );
                }
            });
            ui.menu_button("View", |ui| {
                for (i, name) in VIEW_NAMES.iter().enumerate() {
                    if ui.button(format!("Maximise {name}")).clicked() {
                        app.settings.maximised = Some(i);
                        ui.close();
                    }
                }
                if ui.button("All four views").clicked() {
                    app.settings.maximised = None;
                    ui.close();
                }
                if ui.button("Reset view (Ctrl+R)").clicked() {
                    app.reset_view();
                    ui.close();
                }
            });
            if ui.button("Help (F1)").clicked() {
                app.ui.show_help = !app.ui.show_help;
            }
            ui.separator();
            let label = ui.label("Open:");
            let field = ui
                .add(
                    egui::TextEdit::singleline(&mut app.ui.open_path)
                        .hint_text("file, DICOM folder or DICOMweb series URL")
                        .desired_width(320.0),
                )
                .labelled_by(label.id);
            let enter = field.lost_focus() && ui.input(|i| i.key_pressed(egui::Key::Enter));
            if (ui.button("Open").clicked() || enter) && !app.ui.open_path.trim().is_empty() {
                app.open(vec![PathBuf::from(app.ui.open_path.trim())], None);
            }
        });
    });
}

pub fn status_bar_ui(app: &mut Viewer, ui: &mut egui::Ui) {
    egui::Panel::bottom("status").show(ui, |ui| {
        ui.horizontal(|ui| {
            if let Some(l) = &app.loading {
                match l.fraction() {
                    Some((f, stage)) => {
                        ui.add(
                            egui::ProgressBar::new(f).desired_width(200.0).text(format!("{stage} {:.0} %", f * 100.0)),
                        );
                    }
                    None => {
                        ui.spinner();
                        ui.label("loading…");
                    }
                }
                if ui.button("Cancel").clicked() {
                    app.cancel_loading();
                }
                ui.separator();
            }
            match app.link.frame_ms {
                Some(ms) => ui.label(format!("frame {ms:.0} ms at {:.0} % resolution", app.link.frame_scale * 100.0)),
                None => ui.label("frame —"),
            };
            ui.separator();
            ui.label(&app.link.adapter);
            if let Some(r) = &app.ui.hover_readout {
                ui.separator();
                ui.label(RichText::new(r).monospace());
            }
            if let [a, b] = app.study.measure[..] {
                ui.separator();
                ui.label(format!("distance {:.2} mm", crate::mpr::distance_mm(a, b)));
            }
        });
    });
}

pub fn side_panel_ui(app: &mut Viewer, ui: &mut egui::Ui) {
    egui::Panel::left("controls").default_size(330.0).resizable(true).show(ui, |ui| {
        egui::ScrollArea::vertical().show(ui, |ui| {
            volume_ui(app, ui);
            presets_ui(app, ui);
            rendering_ui(app, ui);
            light_ui(app, ui);
            transfer_ui(app, ui);
            slices_ui(app, ui);
            clipping_ui(app, ui);
            export_ui(app, ui);
        });
    });
}

fn volume_ui(app: &mut Viewer, ui: &mut egui::Ui) {
    egui::CollapsingHeader::new("Volume").default_open(true).show(ui, |ui| {
        let Some(v) = &app.study.volume else {
            ui.label("no volume");
            return;
        };
        let d = v.dims();
        let s = v.spacing_mm();
        let r = v.value_range();
        ui.label(RichText::new(&app.study.label).strong());
        egui::Grid::new("info").num_columns(2).show(ui, |ui| {
            ui.label("dims");
            ui.label(format!("{} × {} × {}", d[0], d[1], d[2]));
            ui.end_row();
            ui.label("spacing");
            ui.label(format!("{:.3} × {:.3} × {:.3} mm", s.x, s.y, s.z));
            ui.end_row();
            ui.label("modality");
            ui.label(v.modality().name());
            ui.end_row();
            ui.label("values");
            ui.label(format!("{:.0} … {:.0} {}", r.min, r.max, v.unit().symbol()));
            ui.end_row();
            ui.label("voxel type");
            ui.label(v.voxel_type().name());
            ui.end_row();
        });
        for w in v.warnings() {
            ui.colored_label(egui::Color32::from_rgb(230, 180, 80), format!("warning: {w}"));
        }
    });
}

fn presets_ui(app: &mut Viewer, ui: &mut egui::Ui) {
    egui::CollapsingHeader::new("Presets").default_open(true).show(ui, |ui| {
        let all = app.ui.presets.presets(crate::preset::PresetStore::user().as_ref());
        let mut chosen = None;
        egui::ComboBox::from_label("Preset").selected_text(app.study.preset_name.clone()).width(220.0).show_ui(
            ui,
            |ui| {
                for group in PresetModality::ALL {
                    let members: Vec<&Preset> = all.iter().filter(|p| p.modality == group).collect();
                    if members.is_empty() {
                        continue;
                    }
                    ui.label(RichText::new(group.name()).strong());
                    for p in members {
                        if ui.selectable_label(p.name == app.study.preset_name, &p.name).clicked() {
                            chosen = Some(p.clone());
                        }
                    }
                }
            },
        );
        if let Some(p) = chosen {
            app.apply_preset(&p);
            app.touch();
        }
        ui.horizontal(|ui| {
            let label = ui.label("name");
            ui.text_edit_singleline(&mut app.ui.new_preset_name).labelled_by(label.id);
            if ui.button("Save as preset").clicked() {
                preset_files::save_preset(app);
            }
        });
        ui.horizontal(|ui| {
            if ui.button("Export penumbra JSON").clicked() {
                preset_files::export_preset(app, false);
            }
            if ui.button("Export ParaView JSON").clicked() {
                preset_files::export_preset(app, true);
            }
            if ui.button("Import…").clicked()
                && let Some(path) = rfd::FileDialog::new().pick_file()
            {
                preset_files::import_preset(app, &path);
            }
        });
        if let Some(s) = &app.ui.preset_status {
            ui.small(s);
        }
    });
}

/// Asks whether a pending write may replace the file it names.
fn replace_dialog_ui(app: &mut Viewer, ctx: &egui::Context) {
    let Some(pending) = &app.ui.pending_replace else { return };
    let mut answer = None;
    egui::Window::new("Replace the file?").collapsible(false).resizable(false).show(ctx, |ui| {
        ui.label(format!("{} already exists.", pending.path.display()));
        ui.label("Replacing it loses what it holds now.");
        ui.horizontal(|ui| {
            if ui.button("Replace").clicked() {
                answer = Some(true);
            }
            if ui.button("Keep the file").clicked() {
                answer = Some(false);
            }
        });
    });
    if let Some(replace) = answer {
        preset_files::answer_replace(app, replace);
    }
}

fn rendering_ui(app: &mut Viewer, ui: &mut egui::Ui) {
    egui::CollapsingHeader::new("Rendering").default_open(true).show(ui, |ui| {
        let before = app.study.params;
        egui::ComboBox::from_label("Mode").selected_text(app.study.params.mode.name()).show_ui(ui, |ui| {
            for m in Mode::ALL {
                ui.selectable_value(&mut app.study.params.mode, m, m.name());
            }
        });
        let mut backend = app.settings.backend;
        egui::ComboBox::from_label("Renderer").selected_text(backend.name()).show_ui(ui, |ui| {
            for b in BackendChoice::ALL {
                ui.selectable_value(&mut backend, b, b.name()).on_hover_text(match b {
                    BackendChoice::Auto => "a hardware GPU, else the CPU renderer (faster than software Vulkan)",
                    BackendChoice::Gpu => "any GPU adapter, Mesa's software lavapipe included",
                    BackendChoice::Cpu => "the CPU renderer",
                });
            }
        });
        if backend != app.settings.backend {
            app.set_backend(backend);
        }
        gpu_memory_ui(app, ui);
        let min = app.study.volume.as_ref().map_or(1.0, |v| v.spacing_mm().min_element());
        let mut voxels = app.study.params.slice_spacing_mm.map_or(0.5, |d| d / min);
        if ui.add(egui::Slider::new(&mut voxels, 0.1..=2.0).text("slice spacing (voxels)")).changed() {
            app.study.params.slice_spacing_mm = Some(voxels * min);
        }
        ui.checkbox(&mut app.study.params.gradient_specular, "gradient specular (surfaces shine, speckle stays matte)");
        ui.add(egui::Slider::new(&mut app.study.params.shading.specular, 0.0..=2.0).text("specular"));
        let mut bg = app.settings.background;
        ui.horizontal(|ui| {
            ui.label("background");
            if ui.color_edit_button_rgb(&mut bg).changed() {
                app.settings.background = bg;
            }
        });
        app.study.params.background = [bg[0], bg[1], bg[2], 1.0];
        if app.study.params != before {
            app.touch();
        }
    });
}

/// The GPU memory a volume may take: over it the GPU draws from bricks,
/// each at the resolution that fits (`view --gpu-memory` sets it too).
fn gpu_memory_ui(app: &mut Viewer, ui: &mut egui::Ui) {
    const CHOICES: [Option<u64>; 9] = [
        None,
        Some(64 << 20),
        Some(256 << 20),
        Some(512 << 20),
        Some(1 << 30),
        Some(2 << 30),
        Some(4 << 30),
        Some(8 << 30),
        Some(16 << 30),
    ];
    let name = |bytes: Option<u64>| bytes.map_or("all the GPU allows".to_string(), crate::io::human_bytes);
    let mut chosen = app.settings.gpu_memory;
    egui::ComboBox::from_label("GPU memory")
        .selected_text(name(chosen))
        .show_ui(ui, |ui| {
            for c in CHOICES {
                ui.selectable_value(&mut chosen, c, name(c));
            }
        })
        .response
        .on_hover_text(
            "the GPU memory a volume may take: beyond it, bricks of the resolution that fits where it shows",
        );
    if chosen != app.settings.gpu_memory {
        app.set_gpu_memory(chosen);
    }
}

fn light_ui(app: &mut Viewer, ui: &mut egui::Ui) {
    egui::CollapsingHeader::new("Light").default_open(true).show(ui, |ui| {
        let before = app.study.params.light;
        ui.horizontal(|ui| {
            light_widget_ui(ui, &mut app.study.params.light, 120.0);
            ui.vertical(|ui| {
                let l = &mut app.study.params.light;
                let mut aperture = l.aperture_rad.to_degrees();
                let mut tilt = l.tilt_rad.to_degrees();
                let mut rotation = l.rotation_rad.to_degrees();
                ui.add(egui::Slider::new(&mut aperture, 5.0..=60.0).text("aperture °"));
                // Past 90° the light is behind the volume (back and rim light).
                ui.add(egui::Slider::new(&mut tilt, 0.0..=180.0).text("tilt °"));
                ui.add(egui::Slider::new(&mut rotation, 0.0..=360.0).text("rotation °"));
                l.aperture_rad = aperture.to_radians();
                l.tilt_rad = tilt.to_radians();
                l.rotation_rad = rotation.to_radians();
                let mut patient = matches!(l.frame, LightFrame::Patient { .. });
                if ui.checkbox(&mut patient, "light stays with the patient").changed() {
                    l.frame = if patient {
                        // Fix the current direction in patient space (anterior view's axes).
                        let d = crate::geometry::Light::patient_direction_from_anterior(l.tilt_rad, l.rotation_rad);
                        LightFrame::Patient { direction_in_world: d }
                    } else {
                        LightFrame::Camera
                    };
                }
            });
        });
        if app.study.params.light != before {
            app.touch();
        }
    });
}

fn transfer_ui(app: &mut Viewer, ui: &mut egui::Ui) {
    egui::CollapsingHeader::new("Transfer function").default_open(false).show(ui, |ui| {
        let Some(v) = &app.study.volume else { return };
        let range = v.value_range();
        if transfer_editor_ui(ui, &mut app.study.tf, app.study.histogram.as_ref(), range, &mut app.ui.editor) {
            app.transfer_changed();
            app.touch();
        }
    });
}

fn slices_ui(app: &mut Viewer, ui: &mut egui::Ui) {
    egui::CollapsingHeader::new("Slices").default_open(true).show(ui, |ui| {
        ui.horizontal(|ui| {
            ui.add(egui::DragValue::new(&mut app.study.window.width).speed(2.0).range(1.0..=1e6).prefix("W "));
            ui.add(egui::DragValue::new(&mut app.study.window.centre).speed(2.0).prefix("L "));
            egui::ComboBox::from_label("CT window").selected_text("choose").show_ui(ui, |ui| {
                for (name, w) in crate::transfer::CT_WINDOWS {
                    if ui.selectable_label(false, name).clicked() {
                        app.study.window = w;
                    }
                }
            });
        });
        ui.horizontal(|ui| {
            ui.add(egui::DragValue::new(&mut app.settings.slab_mm).speed(0.5).range(0.0..=200.0).suffix(" mm slab"));
            for mode in [SlabMode::Mip, SlabMode::MinIp, SlabMode::Mean] {
                ui.selectable_value(&mut app.settings.slab_mode, mode, mode.name());
            }
        });
        ui.checkbox(&mut app.settings.slice_colours, "slices in the transfer function's colours");
        ui.horizontal(|ui| {
            let mut oblique = app.study.oblique.is_some();
            if ui.checkbox(&mut oblique, "oblique view (for sagittal)").changed() {
                app.study.oblique = oblique.then_some(crate::mpr::Orientation::Sagittal.normal());
            }
            let first_plane = app.study.params.clipping.planes.iter().flatten().next().copied();
            if let Some(plane) = first_plane
                && ui.button("along clip plane 1").clicked()
            {
                app.study.oblique = Some(plane.normal.normalize());
            }
        });
        let p = app.study.cursor.point_mm;
        ui.label(format!("crosshair ({:.1}, {:.1}, {:.1}) mm", p.x, p.y, p.z));
        ui.small("click: crosshair · wheel: slice · right-drag: window/level · shift-click: measure · ctrl-drag: turn the oblique view");
    });
}

fn clipping_ui(app: &mut Viewer, ui: &mut egui::Ui) {
    egui::CollapsingHeader::new("Clipping").default_open(false).show(ui, |ui| {
        let before = app.study.params.clipping;
        let mut remove = None;
        for (i, slot) in app.study.params.clipping.planes.iter_mut().enumerate() {
            let Some(plane) = slot else { continue };
            ui.horizontal(|ui| {
                ui.checkbox(&mut plane.enabled, format!("plane {}", i + 1));
                ui.checkbox(&mut plane.flip, "flip");
                // Move the plane along its normal.
                let n = plane.normal.normalize_or_zero();
                let mut at = plane.point_mm.dot(n);
                if ui.add(egui::DragValue::new(&mut at).speed(0.5).suffix(" mm")).changed() {
                    plane.point_mm += n * (at - plane.point_mm.dot(n));
                }
                if ui.small_button("✕").clicked() {
                    remove = Some(i);
                }
            });
        }
        if let Some(i) = remove {
            app.study.params.clipping.planes[i] = None;
        }
        let count = app.study.params.clipping.planes.iter().flatten().count();
        if count < MAX_CLIP_PLANES
            && ui.button(format!("Add a plane ({} view, at the crosshair)", VIEW_NAMES[app.ui.active_view])).clicked()
        {
            let orientation = app.study.orientation(app.ui.active_view.clamp(1, 3) - 1);
            app.study.params.clipping.push(ClipPlane::new(app.study.cursor.point_mm, orientation.normal()));
        }
        if let Some(v) = &app.study.volume {
            let d = v.dims();
            let mut on = app.study.params.clipping.crop.is_some();
            ui.checkbox(&mut on, "crop box (voxel indices)");
            if on {
                let max = glam::DVec3::new(d[0] as f64 - 1.0, d[1] as f64 - 1.0, d[2] as f64 - 1.0);
                let crop = app.study.params.clipping.crop.get_or_insert(CropBox {
                    min: glam::DVec3::ZERO,
                    max,
                    space: CropSpace::Index,
                });
                for (axis, name) in ["x", "y", "z"].iter().enumerate() {
                    ui.horizontal(|ui| {
                        ui.label(*name);
                        ui.add(egui::DragValue::new(&mut crop.min[axis]).range(0.0..=max[axis]).speed(0.5));
                        ui.add(egui::DragValue::new(&mut crop.max[axis]).range(0.0..=max[axis]).speed(0.5));
                    });
                }
            } else {
                app.study.params.clipping.crop = None;
            }
        }
        if app.study.params.clipping != before {
            app.touch();
        }
    });
}

fn export_ui(app: &mut Viewer, ui: &mut egui::Ui) {
    egui::CollapsingHeader::new("Screenshots").default_open(false).show(ui, |ui| {
        ui.horizontal(|ui| {
            let label = ui.label("folder");
            ui.text_edit_singleline(&mut app.settings.export_dir).labelled_by(label.id);
        });
        ui.horizontal(|ui| {
            ui.label("scale");
            for s in [1, 2, 4] {
                ui.selectable_value(&mut app.settings.screenshot_scale, s, format!("{s}×"));
            }
        });
        ui.horizontal_wrapped(|ui| {
            for (i, name) in VIEW_NAMES.iter().enumerate() {
                if ui.button(*name).clicked() {
                    super::views::export_view(app, i);
                }
            }
            if ui.button("Window (1×)").clicked() {
                let path = super::views::export_path(app, "window", "png");
                let ctx = ui.ctx().clone();
                ctx.request_screenshot(move |image| {
                    // export_path never names an existing file.
                    if let Err(e) = super::save_screenshot(&image, &path, false) {
                        eprintln!("penumbra: {}: {e}", path.display());
                    }
                });
            }
        });
        super::movie_export::movie_ui(app, ui);
    });
}

pub fn dialogs_ui(app: &mut Viewer, ctx: &egui::Context) {
    replace_dialog_ui(app, ctx);
    super::pacs::pacs_dialog_ui(app, ctx);
    if let Some(e) = app.ui.error.clone() {
        let mut open = true;
        egui::Window::new("Could not open").open(&mut open).collapsible(false).show(ctx, |ui| {
            ui.colored_label(egui::Color32::from_rgb(255, 120, 110), &e);
        });
        if !open {
            app.ui.error = None;
        }
    }
    if let Some((paths, series)) = app.ui.series_choice.clone() {
        egui::Window::new("Choose a series").collapsible(false).show(ctx, |ui| {
            ui.label("The folder holds several series:");
            for s in &series {
                if ui.button(s.to_string()).clicked() {
                    app.open(paths.clone(), Some(s.uid.clone()));
                }
            }
            if ui.button("Cancel").clicked() {
                app.ui.series_choice = None;
            }
        });
    }
    if app.ui.show_help {
        egui::Window::new("Help").open(&mut app.ui.show_help).show(ctx, |ui| {
            egui::Grid::new("keys").num_columns(2).show(ui, |ui| {
                for (k, what) in [
                    ("left-drag (3D)", "rotate"),
                    ("right-drag / wheel (3D)", "zoom"),
                    ("middle-drag (3D)", "pan"),
                    ("click (slice)", "move the crosshair"),
                    ("wheel (slice)", "step one voxel layer"),
                    ("right-drag (slice)", "window (x) and level (y)"),
                    ("shift-click (slice)", "measure between two points"),
                    ("ctrl-drag (oblique)", "turn the oblique plane about the crosshair"),
                    ("double-click a view", "maximise / restore"),
                    ("drop files", "open them"),
                    ("Ctrl+M", "maximise the 3D view"),
                    ("Ctrl+R", "reset the view"),
                    ("Esc", "all views, clear the measurement"),
                    ("F1", "this help"),
                ] {
                    ui.label(RichText::new(k).monospace());
                    ui.label(what);
                    ui.end_row();
                }
            });
        });
    }
    if !app.ui.notes.is_empty() {
        let mut clear = false;
        egui::Window::new("Messages").default_open(true).anchor(egui::Align2::RIGHT_BOTTOM, [-10.0, -40.0]).show(
            ctx,
            |ui| {
                for n in app.ui.notes.iter().rev().take(6) {
                    ui.label(n);
                }
                clear = ui.button("Dismiss").clicked();
            },
        );
        if clear {
            app.ui.notes.clear();
        }
    }
}
