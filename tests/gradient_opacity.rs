//! Gradient opacity (imported from Slicer presets, edited, exported) is
//! applied by every compositing mode on GPU and CPU: a sample's opacity is
//! the scalar opacity times the factor at its gradient magnitude, so
//! homogeneous regions fade and surfaces stay.

mod common;

use common::render::{cpu, difference, draw, gpu, top_view, write_diff};
use penumbra::frame::{FrameParams, Mode};
use penumbra::phantom::PhantomKind;
use penumbra::transfer::{ColourPoint, OpacityPoint, TransferFunction};
use penumbra::volume::Volume;

/// The scene's tissue (40 HU) and bone, both half opaque per reference distance.
fn tissue_and_bone() -> TransferFunction {
    TransferFunction::new(
        vec![ColourPoint::new(-1000.0, [0.9, 0.6, 0.5]), ColourPoint::new(2000.0, [1.0, 1.0, 1.0])],
        vec![OpacityPoint::new(-200.0, 0.0), OpacityPoint::new(0.0, 0.3), OpacityPoint::new(2000.0, 0.3)],
    )
}

/// Factor 0 inside homogeneous regions, 1 across boundaries.
fn edges() -> TransferFunction {
    tissue_and_bone().with_gradient_opacity(vec![OpacityPoint::new(5.0, 0.0), OpacityPoint::new(50.0, 1.0)])
}

fn scene() -> Volume {
    PhantomKind::ShadowScene.generate([48, 48, 48])
}

/// Seen from the side, so rays cross homogeneous tissue and bone, over a
/// transparent background: the image's alpha is what the rays gathered.
fn params(mode: Mode) -> FrameParams {
    let mut p = top_view(mode, (96, 96));
    p.camera.elevation_rad = 0.4;
    p.background = [0.0; 4];
    p
}

fn mean_alpha(image: &image::RgbaImage) -> f64 {
    image.pixels().map(|p| p[3] as f64).sum::<f64>() / (image.width() * image.height()) as f64 / 255.0
}

const COMPOSITING: [Mode; 5] = [Mode::Mdos, Mode::Dos, Mode::Slicing, Mode::Phong, Mode::Raycast];

#[test]
fn a_gradient_opacity_of_zero_hides_everything_in_every_compositing_mode() {
    let v = scene();
    let none = tissue_and_bone().with_gradient_opacity(vec![OpacityPoint::new(0.0, 0.0), OpacityPoint::new(1e6, 0.0)]);
    for mode in COMPOSITING {
        let shown = mean_alpha(&draw(&v, &tissue_and_bone(), &params(mode)));
        assert!(shown > 0.3, "{mode}: the scene itself is nearly transparent ({shown:.2})");
        let hidden = draw(&v, &none, &params(mode));
        assert_eq!(hidden.pixels().filter(|p| p[3] > 0).count(), 0, "{mode}: samples shown at gradient opacity 0");
    }
}

#[test]
fn homogeneous_regions_fade_and_surfaces_stay() {
    let v = scene();
    let edges = edges();
    for mode in COMPOSITING {
        let (all, surfaces) = (draw(&v, &tissue_and_bone(), &params(mode)), draw(&v, &edges, &params(mode)));
        let (a, s) = (mean_alpha(&all), mean_alpha(&surfaces));
        // Where rays cross the tissue's interior, it no longer hides what lies behind.
        let cleared = all.pixels().zip(surfaces.pixels()).filter(|(p, q)| p[3] as i32 - q[3] as i32 > 50).count();
        let share = cleared as f64 / (all.width() * all.height()) as f64;
        eprintln!("{mode}: mean alpha {a:.3} without, {s:.3} with gradient opacity; {share:.2} of pixels clearer");
        assert!(s < 0.9 * a && s > 0.1, "{mode}: mean alpha {s:.3} with gradient opacity, {a:.3} without");
        assert!(share > 0.15, "{mode}: only {share:.2} of the pixels clearer by 50 levels of alpha");
    }
}

#[test]
fn gpu_and_cpu_apply_it_alike() {
    let v = scene();
    let edges = edges();
    for mode in COMPOSITING {
        let name = format!("gradient-opacity-{mode}");
        let mut p = params(mode);
        p.background = [0.0, 0.0, 0.0, 1.0];
        let Some(g) = gpu(&v, &edges, &p, &name) else { return };
        let c = cpu(&v, &edges, &p);
        let d = difference(&g, &c);
        eprintln!("{name}: mean {:.4}, p99.9 {}, max {}", d.mean, d.p999, d.max);
        if d.mean > 1.0 || d.p999 > 4.0 {
            let path = write_diff(&name, &g, &c);
            panic!("{name}: GPU vs CPU mean {:.3}, p99.9 {}; see {}", d.mean, d.p999, path.display());
        }
    }
}
