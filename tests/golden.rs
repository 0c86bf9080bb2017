//! Golden images: each mode on the shadow scene, 256×160, compared with
//! `tests/golden/<mode>.png` under one tolerance table. On failure the
//! actual image and an amplified difference go to target/test-output/.
//! `PENUMBRA_BLESS=1 cargo test --test golden` rewrites the goldens (look
//! at them before committing).

mod common;

use common::render::{difference, draw, top_view, write_diff};
use penumbra::frame::Mode;
use penumbra::phantom::PhantomKind;
use penumbra::transfer::TransferFunction;
use std::path::PathBuf;

/// (mode, mean |Δ|, 99.9th percentile |Δ|) in 8-bit levels. Set on
/// lavapipe (Mesa 22.3.6, LLVM 15), where the images are reproduced
/// exactly; the margin is for other drivers' texture filtering precision
/// (real GPUs interpolate with 8-bit sub-texel weights) and their rounding
/// of pow and of float-to-unorm conversion, within the GPU-vs-CPU bound.
const TOLERANCES: [(Mode, f64, f64); 6] = [
    (Mode::Mdos, 1.0, 4.0),
    (Mode::Dos, 1.0, 4.0),
    (Mode::Slicing, 1.0, 4.0),
    (Mode::Phong, 1.0, 4.0),
    (Mode::Raycast, 1.0, 4.0),
    (Mode::Mip, 1.0, 4.0),
];

fn golden_path(mode: Mode) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("tests/golden/{mode}.png"))
}

#[test]
fn every_mode_matches_its_golden_image() {
    let v = PhantomKind::ShadowScene.generate([64, 64, 64]);
    let tf = TransferFunction::default_for(v.modality(), v.value_range());
    let bless = std::env::var_os("PENUMBRA_BLESS").is_some();
    let mut failures = Vec::new();
    for (mode, mean, p999) in TOLERANCES {
        let actual = draw(&v, &tf, &top_view(mode, (256, 160)));
        let path = golden_path(mode);
        if bless {
            actual.save(&path).expect("write golden");
            continue;
        }
        let expected = image::open(&path)
            .unwrap_or_else(|e| panic!("{}: {e} (PENUMBRA_BLESS=1 writes it)", path.display()))
            .to_rgba8();
        let d = difference(&actual, &expected);
        if d.mean > mean || d.p999 > p999 {
            let diff = write_diff(&format!("golden-{mode}"), &actual, &expected);
            failures.push(format!(
                "{mode}: mean {:.3}, p99.9 {} (allowed {mean}, {p999}); see {}",
                d.mean,
                d.p999,
                diff.display()
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
