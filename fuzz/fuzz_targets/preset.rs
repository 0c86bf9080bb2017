#![no_main]
//! Arbitrary bytes as a preset file of each importer: penumbra JSON, 3D
//! Slicer presets.xml, .vp and .vp.json, ParaView / VolView JSON (the
//! first byte picks the file name, so the importer, the rest is the file).

#[path = "common.rs"]
mod common;

const NAMES: [&str; 5] = ["preset.json", "presets.xml", "preset.vp", "preset.vp.json", "paraview.json"];

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let Some((&pick, body)) = data.split_first() else { return };
    let path = common::write(NAMES[pick as usize % NAMES.len()], body);
    if let Ok((presets, _)) = penumbra::preset::import_file(&path) {
        for p in presets {
            p.validate().expect("an imported preset validates");
            let _ = p.transfer_function();
            let _ = penumbra::preset::to_paraview_json(&p);
        }
    }
});
