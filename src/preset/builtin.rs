//! The built-in presets: `presets/*.json`, embedded at compile time
//! (written by `scripts/generate-presets` from 3D Slicer's published
//! presets, and by hand where Slicer has none; each says its source).

use super::model::Preset;
use std::sync::OnceLock;

const FILES: [(&str, &str); 22] = [
    ("ct-aorta-aaa.json", include_str!("../../presets/ct-aorta-aaa.json")),
    ("ct-bone-soft-tissue-clear.json", include_str!("../../presets/ct-bone-soft-tissue-clear.json")),
    ("ct-bone.json", include_str!("../../presets/ct-bone.json")),
    ("ct-bones-false-colour.json", include_str!("../../presets/ct-bones-false-colour.json")),
    ("ct-cardiac.json", include_str!("../../presets/ct-cardiac.json")),
    ("ct-chest-vessels.json", include_str!("../../presets/ct-chest-vessels.json")),
    ("ct-coronary-arteries.json", include_str!("../../presets/ct-coronary-arteries.json")),
    ("ct-fat.json", include_str!("../../presets/ct-fat.json")),
    ("ct-lung.json", include_str!("../../presets/ct-lung.json")),
    ("ct-mip.json", include_str!("../../presets/ct-mip.json")),
    ("ct-muscle.json", include_str!("../../presets/ct-muscle.json")),
    ("ct-soft-tissue.json", include_str!("../../presets/ct-soft-tissue.json")),
    ("ct-x-ray.json", include_str!("../../presets/ct-x-ray.json")),
    ("micro-ct-bone-16-bit.json", include_str!("../../presets/micro-ct-bone-16-bit.json")),
    ("micro-ct-bone-8-bit.json", include_str!("../../presets/micro-ct-bone-8-bit.json")),
    ("mr-angiography.json", include_str!("../../presets/mr-angiography.json")),
    ("mr-default.json", include_str!("../../presets/mr-default.json")),
    ("mr-mip.json", include_str!("../../presets/mr-mip.json")),
    ("mr-t2-brain.json", include_str!("../../presets/mr-t2-brain.json")),
    ("us-cardiac-3d-echo.json", include_str!("../../presets/us-cardiac-3d-echo.json")),
    ("us-fetal.json", include_str!("../../presets/us-fetal.json")),
    ("us-generic.json", include_str!("../../presets/us-generic.json")),
];

/// Every built-in preset, in file order.
pub fn builtin() -> &'static [Preset] {
    static PRESETS: OnceLock<Vec<Preset>> = OnceLock::new();
    PRESETS.get_or_init(|| {
        FILES
            .iter()
            .map(|(file, text)| {
                // Embedded at compile time and parsed in the tests: a failure here is a build defect.
                serde_json::from_str(text).unwrap_or_else(|e| panic!("built-in preset presets/{file}: {e}"))
            })
            .collect()
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::preset::PresetModality;

    #[test]
    fn every_builtin_parses_validates_and_cites_a_source() {
        let presets = builtin();
        assert!(presets.len() >= 20);
        for p in presets {
            p.validate().unwrap_or_else(|(f, r)| panic!("{}: {f}: {r}", p.name));
            assert!(p.source.len() > 30, "{} says where its numbers come from", p.name);
        }
        for group in
            [PresetModality::Ct, PresetModality::Cta, PresetModality::Mr, PresetModality::Us, PresetModality::MicroCt]
        {
            assert!(presets.iter().any(|p| p.modality == group), "a {} preset", group.name());
        }
        let mut names: Vec<String> = presets.iter().map(|p| crate::preset::slug(&p.name)).collect();
        names.sort();
        names.dedup();
        assert_eq!(names.len(), presets.len(), "names are unique");
    }
}
