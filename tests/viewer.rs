//! The desktop viewer driven through egui_kittest: real widgets, real
//! clicks and drags, the real render thread (on lavapipe).

mod common;

use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use penumbra::app::{Viewer, ViewerOptions};
use std::time::{Duration, Instant};

fn harness() -> Harness<'static, Viewer> {
    // A private config folder: the preset store must not touch the user's.
    let config = std::env::temp_dir().join(format!("penumbra-viewer-test-{}", std::process::id()));
    static CONFIG: std::sync::Once = std::sync::Once::new();
    // SAFETY: once, by the first test to start, before it starts a viewer;
    // the tests starting beside it do no more than wait on this Once.
    #[allow(unsafe_code)] // set_var: the one way to give the viewer its config folder
    CONFIG.call_once(|| unsafe { std::env::set_var("PENUMBRA_CONFIG_DIR", &config) });
    let mut h = Harness::builder()
        .with_size(egui::vec2(1400.0, 900.0))
        .build_eframe(|cc| Viewer::new(cc, ViewerOptions::default()));
    h.run_steps(3);
    h
}

/// Steps the UI until `done` holds (the loader and render thread work in the background).
fn step_until(h: &mut Harness<'static, Viewer>, what: &str, done: impl Fn(&Viewer) -> bool) {
    let start = Instant::now();
    while !done(h.state()) {
        assert!(start.elapsed() < Duration::from_secs(60), "timed out waiting for {what}");
        h.step();
        std::thread::sleep(Duration::from_millis(20));
    }
    h.run_steps(2);
}

#[test]
fn choosing_a_preset_changes_the_transfer_function() {
    let mut h = harness();
    let before = h.state().study.tf.clone();
    assert_ne!(h.state().study.preset_name, "CT Muscle");
    h.get_by_label("Preset").click();
    h.run_steps(2);
    h.get_by_label("CT Muscle").click();
    h.run_steps(2);
    assert_eq!(h.state().study.preset_name, "CT Muscle");
    assert_ne!(h.state().study.tf, before, "the transfer function follows the preset");
    let muscle = penumbra::preset::find("CT Muscle", None).unwrap();
    assert_eq!(h.state().study.tf, muscle.transfer_function());
}

#[test]
fn dragging_the_light_widget_moves_the_light() {
    let mut h = harness();
    let before = h.state().study.params.light;
    let rect = h.get_by_label("Light direction").rect();
    let c = rect.center();
    let r = rect.width() / 2.0 - 6.0;
    // From the centre to the lower right: tilt grows, rotation becomes ~315°.
    h.drag_at(c);
    h.step();
    h.hover_at(c + egui::vec2(0.35 * r, 0.35 * r));
    h.step();
    let end = c + egui::vec2(0.7 * r, 0.7 * r);
    h.hover_at(end);
    h.step();
    h.drop_at(end);
    h.run_steps(2);
    let after = h.state().study.params.light;
    assert_ne!(after, before);
    assert!((after.rotation_rad.to_degrees() - 315.0).abs() < 2.0, "rotation {}", after.rotation_rad.to_degrees());
    let expected = penumbra::app::light_disc_point(&after);
    assert!((expected.0.hypot(expected.1) - 0.99).abs() < 0.05, "tilt at the drop point: {expected:?}");
    // The disc maps the whole sphere: near its rim the light is behind.
    assert!(after.tilt_rad.to_degrees() > 170.0, "tilt {}°", after.tilt_rad.to_degrees());
}

#[test]
fn opening_a_bad_file_shows_the_file_and_the_reason() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("broken.nrrd");
    std::fs::write(&bad, b"NRRD0004\ntype: short\ndimension: 3\nsizes: 10 10\n\n").unwrap();
    let mut h = harness();
    h.state_mut().ui.open_path = bad.display().to_string();
    h.get_by_label("Open").click();
    step_until(&mut h, "the load to fail", |v| v.ui.error.is_some() && !v.is_loading());
    let error = h.state().ui.error.clone().unwrap();
    assert!(error.contains("broken.nrrd"), "{error}");
    h.get_by_label("Could not open");
    // The whole message, file and reason, is on screen.
    assert!(error.len() > "broken.nrrd".len() + 10, "a reason is given: {error}");
    h.get_by_label(error.as_str());
    // The previous volume is still there.
    assert!(h.state().study.volume.is_some());
}

#[test]
fn a_click_in_one_slice_view_moves_the_crosshair_in_the_others() {
    let mut h = harness();
    step_until(&mut h, "the slice views", |v| v.link.slices.iter().all(|s| s.geometry.is_some()));
    let before = h.state().study.cursor.point_mm;
    let axial = h.get_by_label("Axial view").rect();
    let coronal_before = h.state().link.slices[1].geometry.unwrap();
    let sagittal_before = h.state().link.slices[2].geometry.unwrap();
    h.get_by_label("Axial view").hover();
    h.step();
    let at = axial.center() + egui::vec2(axial.width() * 0.2, -axial.height() * 0.15);
    h.hover_at(at);
    h.event(egui::Event::PointerButton {
        pos: at,
        button: egui::PointerButton::Primary,
        pressed: true,
        modifiers: Default::default(),
    });
    h.step();
    h.event(egui::Event::PointerButton {
        pos: at,
        button: egui::PointerButton::Primary,
        pressed: false,
        modifiers: Default::default(),
    });
    h.run_steps(3);
    let after = h.state().study.cursor.point_mm;
    assert!((after.z - before.z).abs() < 1e-9, "the axial plane stays");
    assert!(after.x > before.x + 1.0, "clicked right of centre: towards the patient's left ({before} → {after})");
    assert!(after.y < before.y - 1.0, "clicked above centre: anterior");
    let coronal = h.state().link.slices[1].geometry.unwrap();
    let sagittal = h.state().link.slices[2].geometry.unwrap();
    assert!((coronal.centre_mm.y - after.y).abs() < 1e-9 && coronal != coronal_before, "the coronal view moved");
    assert!((sagittal.centre_mm.x - after.x).abs() < 1e-9 && sagittal != sagittal_before, "the sagittal view moved");
    // And scrolling the coronal view steps one voxel layer along its normal.
    let coronal_rect = h.get_by_label("Coronal view").rect();
    h.hover_at(coronal_rect.center());
    h.event(egui::Event::MouseWheel {
        unit: egui::MouseWheelUnit::Line,
        delta: egui::vec2(0.0, 1.0),
        modifiers: Default::default(),
        phase: egui::TouchPhase::Move,
        source: egui::MouseWheelSource::Wheel,
    });
    h.run_steps(2);
    let spacing = h.state().study.volume.as_ref().unwrap().spacing_mm().y;
    assert!((h.state().study.cursor.point_mm.y - (after.y + spacing)).abs() < 1e-6, "one layer");
}

#[test]
fn dragging_the_3d_view_rotates_it_with_reduced_frames_then_full_quality() {
    let mut h = harness();
    step_until(&mut h, "a first 3D frame", |v| v.link.frame_ms.is_some());
    let before = h.state().study.params.camera;
    let rect = h.get_by_label("3D view").rect();
    let c = rect.center();
    h.drag_at(c);
    h.step();
    for i in 1..=5 {
        h.hover_at(c + egui::vec2(12.0 * i as f32, 4.0 * i as f32));
        h.step();
    }
    let during = h.state().link.frame_scale;
    let base_spacing = h.state().study.params.slice_spacing_mm.expect("the preset sets a spacing");
    let dragging = h.state().requested_frame_params().expect("a frame was asked for");
    h.drop_at(c + egui::vec2(60.0, 20.0));
    h.step();
    let after = h.state().study.params.camera;
    assert!(after.azimuth_rad < before.azimuth_rad - 0.3, "dragging right turns the volume");
    assert!(after.elevation_rad > before.elevation_rad, "dragging down raises the view");
    assert!(during <= 0.5, "interactive frames are reduced: {during}");
    assert_eq!(dragging.slice_spacing_mm, Some(2.0 * base_spacing), "and their slices twice as far apart");
    // Once the drag settles, the next frame asked for has the full slice
    // count again (its size follows the measured cost, not asserted here).
    std::thread::sleep(Duration::from_millis(400));
    h.run_steps(3);
    let idle = h.state().requested_frame_params().unwrap();
    assert_eq!(idle.slice_spacing_mm, Some(base_spacing));
    assert_eq!(idle.camera, h.state().study.params.camera);
}

#[test]
fn the_oblique_view_replaces_the_sagittal_one_and_turns_with_ctrl_drag() {
    let mut h = harness();
    h.get_by_label("oblique view (for sagittal)").click();
    h.run_steps(3);
    let first = h.state().link.slices[2].geometry.expect("a slice view");
    assert!(matches!(first.orientation, penumbra::mpr::Orientation::Oblique { .. }));
    let before = h.state().study.cursor.point_mm;
    let rect = h.get_by_label("Sagittal view").rect();
    let c = rect.center();
    // Ctrl held for the whole drag.
    h.event(egui::Event::ModifiersChanged(egui::Modifiers::COMMAND));
    h.drag_at(c);
    h.step();
    for i in 1..=4 {
        h.hover_at(c + egui::vec2(10.0 * i as f32, 0.0));
        h.step();
    }
    h.drop_at(c + egui::vec2(40.0, 0.0));
    h.step();
    h.event(egui::Event::ModifiersChanged(egui::Modifiers::NONE));
    h.run_steps(2);
    let turned = h.state().link.slices[2].geometry.unwrap();
    let angle = first.normal().angle_between(turned.normal()).to_degrees();
    assert!(angle > 5.0, "the plane turned by {angle:.1}°");
    assert_eq!(h.state().study.cursor.point_mm, before, "turning does not move the crosshair");
}

#[test]
fn exporting_onto_an_existing_file_asks_first() {
    let dir = tempfile::tempdir().unwrap();
    let mut h = harness();
    step_until(&mut h, "the phantom", |v| v.study.volume.is_some());
    h.state_mut().settings.export_dir = dir.path().display().to_string();
    h.get_by_label("Export penumbra JSON").click();
    h.run_steps(2);
    let written: Vec<_> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().path()).collect();
    assert_eq!(written.len(), 1, "{written:?}");
    let file = &written[0];
    assert!(h.state().ui.pending_replace.is_none(), "a new file needs no question");
    std::fs::write(file, "the user's own notes").unwrap();
    // Again: nothing is written until the user answers; "Keep the file" keeps it.
    h.get_by_label("Export penumbra JSON").click();
    h.run_steps(2);
    assert!(h.state().ui.pending_replace.is_some(), "the viewer asks");
    assert_eq!(std::fs::read_to_string(file).unwrap(), "the user's own notes");
    h.get_by_label("Keep the file").click();
    h.run_steps(2);
    assert!(h.state().ui.pending_replace.is_none());
    assert_eq!(std::fs::read_to_string(file).unwrap(), "the user's own notes");
    // And "Replace" replaces it with the preset.
    h.get_by_label("Export penumbra JSON").click();
    h.run_steps(2);
    h.get_by_label("Replace").click();
    h.run_steps(2);
    let (presets, _) = penumbra::preset::import_file(file).expect("the preset was written");
    assert_eq!(presets.len(), 1);
    assert!(h.state().ui.preset_status.as_deref().is_some_and(|s| s.starts_with("exported")));
}

#[test]
fn saving_over_a_user_preset_asks_first() {
    let mut h = harness();
    step_until(&mut h, "the phantom", |v| v.study.volume.is_some());
    let name = format!("Replace test {}", std::process::id());
    h.state_mut().ui.new_preset_name = name.clone();
    h.run_steps(1);
    h.get_by_label("Save as preset").click();
    h.run_steps(2);
    let status = h.state().ui.preset_status.clone().unwrap_or_default();
    assert!(status.starts_with("saved"), "{status}");
    assert!(h.state().ui.pending_replace.is_none());
    let file = penumbra::preset::PresetStore::user().unwrap().path_for(&name);
    std::fs::write(&file, "the user's edit").unwrap();
    // The same name again: asked, and the file kept until the answer.
    h.get_by_label("Save as preset").click();
    h.run_steps(2);
    assert!(h.state().ui.pending_replace.is_some(), "the viewer asks before replacing {name}");
    assert_eq!(std::fs::read_to_string(&file).unwrap(), "the user's edit");
    h.get_by_label("Replace").click();
    h.run_steps(2);
    assert!(h.state().ui.pending_replace.is_none());
    let replaced = penumbra::preset::import_file(&file);
    assert!(
        replaced.is_ok(),
        "replaced by the preset: {:?} {:?}",
        replaced.err().map(|e| e.to_string()),
        h.state().ui.preset_status
    );
    let status = h.state().ui.preset_status.clone().unwrap_or_default();
    assert!(status.starts_with("saved"), "{status}");
}

#[test]
fn a_study_opens_from_orthanc_through_the_pacs_dialog() {
    use common::orthanc::{Orthanc, PASSWORD, USER};
    let test = "a_study_opens_from_orthanc_through_the_pacs_dialog";
    let Some(orthanc) = Orthanc::start(test) else { return };
    let tmp = tempfile::tempdir().unwrap();
    let folder = tmp.path().join("ct");
    let volume = penumbra::phantom::PhantomKind::SheppLogan.generate([24, 20, 16]);
    penumbra::io::dicom::write_series(&volume, &folder, &Default::default(), false).unwrap();
    orthanc.store(&folder);
    let on_disk = penumbra::io::load(&folder, &Default::default()).unwrap();

    let mut h = harness();
    step_until(&mut h, "the phantom", |v| v.study.volume.is_some());
    h.state_mut().network.cache = penumbra::io::dicomweb::Cache::new(tmp.path().join("cache"), 1 << 30);
    h.get_by_label("File").click();
    h.run_steps(2);
    h.get_by_label("Open from PACS…").click();
    h.run_steps(2);
    h.get_by_label("Open from PACS");
    let search = |h: &mut Harness<'static, Viewer>, secret: &str| {
        let d = &mut h.state_mut().pacs;
        (d.server, d.user, d.secret) = (orthanc.dicomweb(), USER.into(), secret.into());
        h.run_steps(1);
        h.get_by_label("Search").click();
        // The click lands on the next frame; then the search runs.
        h.run_steps(1);
        step_until(h, "the search", |v| !v.pacs.is_searching());
    };

    // Refused credentials: said in the error window, the password nowhere.
    search(&mut h, "not-the-password");
    let error = h.state().ui.error.clone().expect("the refusal is shown");
    assert!(error.contains("refused the credentials") && !error.contains("not-the-password"), "{error}");
    h.state_mut().ui.error = None;

    search(&mut h, PASSWORD);
    assert_eq!(h.state().ui.error, None);
    assert_eq!(h.state().pacs.studies.len(), 1, "{}", h.state().pacs.status);
    // The server is saved with its user, never the password.
    let saved = &h.state().settings.pacs.servers;
    assert_eq!(saved.len(), 1);
    assert_eq!((saved[0].url.as_str(), saved[0].user.as_str()), (orthanc.dicomweb().as_str(), USER));
    let settings = serde_json::to_string(&h.state().settings).unwrap();
    assert!(!settings.contains(PASSWORD), "the password is in the settings: {settings}");

    h.get_by_label("Open “penumbra export”").click();
    step_until(&mut h, "the series from Orthanc", |v| {
        !v.is_loading() && v.study.volume.as_ref().is_some_and(|vol| vol.series_uid() == on_disk.series_uid())
            || v.ui.error.is_some()
    });
    assert_eq!(h.state().ui.error, None);
    let opened = h.state().study.volume.clone().unwrap();
    assert_eq!(opened.dims(), on_disk.dims());
    assert_eq!(opened.world_from_index(), on_disk.world_from_index());
    assert_eq!(opened.voxels().as_bytes(), on_disk.voxels().as_bytes());
}

#[test]
fn the_play_button_steps_through_a_4d_volumes_time_points() {
    let dir = tempfile::tempdir().unwrap();
    let cine = dir.path().join("cine.nii");
    common::write_4d_nifti(&cine);
    let mut h = Harness::builder()
        .with_size(egui::vec2(1400.0, 900.0))
        .build_eframe(|cc| Viewer::new(cc, ViewerOptions { paths: vec![cine.clone()], ..Default::default() }));
    step_until(&mut h, "the 4D file", |v| v.timeline.is_some());
    assert_eq!(h.state().timeline.as_ref().unwrap().count, 3);
    let camera = h.state().study.params.camera;
    // Voxel (x, …) of time point t holds 100·t + x.
    let first_voxel = |v: &Viewer| {
        let vol = v.study.volume.as_ref().unwrap();
        i16::from_le_bytes([vol.voxels().as_bytes()[0], vol.voxels().as_bytes()[1]])
    };
    assert_eq!(first_voxel(h.state()), 0);
    h.get_by_label("Play").click();
    for t in [1, 2, 0] {
        // Playback goes on meanwhile: the time point and the volume shown are checked together.
        step_until(&mut h, "the next time point", |v| {
            v.timeline.as_ref().is_some_and(|tl| tl.current == t)
                && first_voxel(v) == 100 * t as i16
                && v.study.volume.as_ref().is_some_and(|vol| vol.time().index == t)
        });
    }
    h.get_by_label("Pause").click();
    h.run_steps(2);
    assert!(!h.state().timeline.as_ref().unwrap().playing);
    // The view is kept from one time point to the next.
    assert_eq!(h.state().study.params.camera, camera);
    // `.` steps forward.
    let before = h.state().timeline.as_ref().unwrap().current;
    h.key_press(egui::Key::Period);
    step_until(&mut h, "the step", |v| v.timeline.as_ref().is_some_and(|tl| tl.current == (before + 1) % 3));
}

#[test]
fn the_screenshots_panel_saves_a_turntable_movie_of_the_3d_view() {
    use image::AnimationDecoder;
    let dir = tempfile::tempdir().unwrap();
    // Tall enough that the open Screenshots panel shows its buttons.
    let mut h = Harness::builder()
        .with_size(egui::vec2(1000.0, 1500.0))
        .build_eframe(|cc| Viewer::new(cc, ViewerOptions::default()));
    step_until(&mut h, "the first frame", |v| v.requested_frame_params().is_some() && v.link.frame_ms.is_some());
    h.state_mut().settings.export_dir = dir.path().display().to_string();
    h.state_mut().movie.motion = penumbra::movie::Motion::Turntable(3);
    h.get_by_label("Screenshots").click();
    h.run_steps(2);
    // At the 3D view's full resolution, whatever the frame budget drew.
    let view = h.get_by_label("3D view").rect();
    let ppp = h.ctx.pixels_per_point();
    let full = ((view.width() * ppp).round() as u32, (view.height() * ppp).round() as u32);
    h.get_by_label("Save movie").click();
    h.run_steps(1);
    assert!(h.state().movie.is_running(), "the movie starts");
    // The CPU renderer draws it beside the other tests: more time than a step_until gives.
    let start = Instant::now();
    while h.state().movie.is_running() {
        assert!(start.elapsed() < Duration::from_secs(300), "timed out waiting for the movie");
        h.step();
        std::thread::sleep(Duration::from_millis(50));
    }
    h.run_steps(2);
    let note = h.state().ui.notes.iter().find(|n| n.contains("movie")).cloned().unwrap();
    assert!(note.starts_with("saved "), "{note}");
    let path = std::path::PathBuf::from(note.trim_start_matches("saved "));
    assert_eq!(path.parent(), Some(dir.path()));
    let decoder =
        image::codecs::gif::GifDecoder::new(std::io::BufReader::new(std::fs::File::open(&path).unwrap())).unwrap();
    let frames: Vec<_> = decoder.into_frames().collect::<Result<_, _>>().unwrap();
    assert_eq!(frames.len(), 3);
    let (fw, fh) = frames[0].buffer().dimensions();
    assert!(fw.abs_diff(full.0) <= 2 && fh.abs_diff(full.1) <= 2, "{fw}×{fh}, the view {full:?}");
    // The turntable turns: the frames differ.
    assert_ne!(frames[0].buffer(), frames[1].buffer());
}

#[test]
fn an_ome_zarr_store_opens_with_its_time_points_and_the_channel_asked() {
    let store = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/omezarr/us-time-v04.ome.zarr");
    let mut h = Harness::builder()
        .with_size(egui::vec2(1400.0, 900.0))
        .build_eframe(|cc| Viewer::new(cc, ViewerOptions { paths: vec![store.clone()], ..Default::default() }));
    step_until(&mut h, "the 4D store", |v| v.timeline.is_some());
    assert_eq!(h.state().timeline.as_ref().unwrap().count, 3);
    assert_eq!(h.state().study.volume.as_ref().unwrap().dims(), [20, 16, 12]);

    // Two channels: the one asked for on the command line.
    let channels =
        std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/omezarr/channels-no-unit-v05.ome.zarr");
    let part = penumbra::io::Part { channel: Some(1), level: None };
    let mut h = Harness::builder().with_size(egui::vec2(1400.0, 900.0)).build_eframe(|cc| {
        Viewer::new(cc, ViewerOptions { paths: vec![channels.clone()], part, ..Default::default() })
    });
    step_until(&mut h, "the channel", |v| v.study.volume.is_some());
    let on_disk = penumbra::io::load(&channels, &penumbra::io::LoadOptions { part, ..Default::default() }).unwrap();
    assert_eq!(h.state().study.volume.as_ref().unwrap().voxels(), on_disk.voxels());
}

#[test]
fn a_gpu_memory_budget_draws_from_bricks_also_after_a_new_transfer_function() {
    const TEST: &str = "a_gpu_memory_budget_draws_from_bricks_also_after_a_new_transfer_function";
    if common::render::gpu_context(TEST).is_none() {
        return;
    }
    let options = ViewerOptions {
        backend: Some(penumbra::render::BackendChoice::Gpu),
        gpu_memory: Some(400 << 10),
        ..Default::default()
    };
    let mut h = Harness::builder().with_size(egui::vec2(1200.0, 800.0)).build_eframe(|cc| Viewer::new(cc, options));
    let bricks = |v: &Viewer| v.ui.notes.iter().filter(|n| n.contains("bricks of 32³")).count();
    step_until(&mut h, "a frame from bricks", |v| v.link.frame_ms.is_some() && bricks(v) >= 1);
    let (shown, before) = (h.state().link.shown_frame, bricks(h.state()));
    h.state_mut().link.send_transfer(common::render::bone_white());
    // The bricks are chosen again for it before the next frame (uploading
    // only those the pool lacks: here the same level-1 bricks serve both).
    step_until(&mut h, "a frame after the new transfer function", |v| v.link.shown_frame > shown);
    assert!(bricks(h.state()) >= before);
    let errors: Vec<&String> = h.state().ui.notes.iter().filter(|n| !n.starts_with("warning")).collect();
    assert!(errors.is_empty() && h.state().ui.error.is_none(), "{errors:?} {:?}", h.state().ui.error);
}

/// A store whose finest level does not fit the memory ceiling loads a
/// coarser one for the 3D view, and the slice views read their planes from
/// the finest level that fits the block cache: the image is the finest
/// level's slice, not the loaded level's.
#[test]
fn slices_of_a_store_too_large_to_load_come_from_its_finest_level() {
    let dir = tempfile::tempdir().unwrap();
    let store = dir.path().join("head.ome.zarr");
    let finest = penumbra::phantom::PhantomKind::SheppLogan.generate([140, 140, 90]);
    penumbra::io::omezarr::write(&finest, &[finest.voxels()], None, &store, false).unwrap();
    let ceiling = finest.voxels().as_bytes().len() as u64 - 1;
    let options = ViewerOptions { paths: vec![store.clone()], max_memory: Some(ceiling), ..Default::default() };
    let mut h = Harness::builder().with_size(egui::vec2(1400.0, 900.0)).build_eframe(|cc| Viewer::new(cc, options));
    step_until(&mut h, "the store and its slices", |v| {
        v.study.volume.is_some() && v.link.slices.iter().all(|s| s.values.is_some())
    });
    let loaded = h.state().study.volume.clone().unwrap();
    assert_eq!(loaded.levels().1, 1, "the level that fits is loaded");
    assert!(h.state().study.finer.is_some());
    let slab = (h.state().settings.slab_mm > 0.0).then_some(penumbra::mpr::Slab {
        thickness_mm: h.state().settings.slab_mm,
        mode: h.state().settings.slab_mode,
    });
    for (view, slice) in h.state().link.slices.iter().enumerate() {
        let shown = slice.values.as_ref().unwrap();
        let request = penumbra::mpr::ResliceRequest { geometry: shown.geometry, slab, clipping: Default::default() };
        // Pixels that differ (NaN outside equals NaN).
        let differ = |other: &penumbra::mpr::SliceValues| {
            assert_eq!((other.geometry, &other.coverage), (shown.geometry, &shown.coverage));
            shown.values.iter().zip(&other.values).filter(|(a, b)| a.to_bits() != b.to_bits()).count()
        };
        assert_eq!(differ(&penumbra::mpr::reslice(&finest, &request)), 0, "view {view}: the finest level's slice");
        let coarse = differ(&penumbra::mpr::reslice(&loaded, &request));
        assert!(coarse > shown.values.len() / 20, "view {view}: not the loaded level's ({coarse} pixels differ)");
    }
    // Paging one slice on: the new planes lie in the blocks already read.
    let decoded = h.state().study.finer.as_ref().unwrap().blocks_decoded();
    let before = h.state().link.slices[0].values.as_ref().unwrap().geometry;
    h.state_mut().study.cursor.point_mm += finest.world_from_index().matrix3.z_axis;
    step_until(&mut h, "the next axial slice", |v| {
        v.link.slices[0].values.as_ref().is_some_and(|s| s.geometry.centre_mm != before.centre_mm)
    });
    assert_eq!(h.state().study.finer.as_ref().unwrap().blocks_decoded(), decoded, "no block read again");
    let errors: Vec<&String> = h.state().ui.notes.iter().filter(|n| !n.starts_with("warning")).collect();
    assert!(errors.is_empty() && h.state().ui.error.is_none(), "{errors:?} {:?}", h.state().ui.error);
}

/// The Rendering panel's GPU memory setting: chosen there, it is kept in
/// the settings; a budget the volume exceeds draws it from bricks, without
/// a new render thread.
#[test]
fn the_gpu_memory_setting_keeps_the_volume_within_its_budget() {
    const TEST: &str = "the_gpu_memory_setting_keeps_the_volume_within_its_budget";
    if common::render::gpu_context(TEST).is_none() {
        return;
    }
    let options = ViewerOptions { backend: Some(penumbra::render::BackendChoice::Gpu), ..Default::default() };
    let mut h = Harness::builder().with_size(egui::vec2(1200.0, 900.0)).build_eframe(|cc| Viewer::new(cc, options));
    let bricks = |v: &Viewer| v.ui.notes.iter().filter(|n| n.contains("bricks of 32³")).count();
    step_until(&mut h, "a frame", |v| v.link.frame_ms.is_some());
    assert_eq!(h.state().settings.gpu_memory, None);
    h.get_by_label("GPU memory").click();
    h.run_steps(2);
    h.get_by_label("64.0 MiB").click();
    h.run_steps(2);
    assert_eq!(h.state().settings.gpu_memory, Some(64 << 20));
    assert_eq!(bricks(h.state()), 0, "the phantom fits in 64 MiB");

    // Smaller than the phantom's 1.7 MiB: bricks.
    let shown = h.state().link.shown_frame;
    h.state_mut().set_gpu_memory(Some(400 << 10));
    step_until(&mut h, "a frame from bricks", |v| v.link.shown_frame > shown && bricks(v) >= 1);
    assert_eq!(h.state().settings.gpu_memory, Some(400 << 10));
    let errors: Vec<&String> = h.state().ui.notes.iter().filter(|n| !n.starts_with("warning")).collect();
    assert!(errors.is_empty() && h.state().ui.error.is_none(), "{errors:?} {:?}", h.state().ui.error);
}
