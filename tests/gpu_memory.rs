//! `--gpu-memory` (issue 21): a volume eight times the budget is drawn
//! from bricks of the levels that fit (or one copy downsampled by the mean)
//! — the volume's textures stay within the budget, the image within mean
//! |Δ| ≤ 8/255 of the fully resident one, the bricks closer to it than the
//! copy.

mod common;

use common::render::{difference, renderer, write_diff};
use penumbra::frame::{FrameParams, Mode};
use penumbra::geometry::Camera;
use penumbra::phantom::PhantomKind;
use penumbra::render::{Budget, OverBudget};
use penumbra::transfer::TransferFunction;

/// A 256 × 256 MDOS frame from 30° round and 20° up.
fn turned_view() -> FrameParams {
    FrameParams {
        width: 256,
        height: 256,
        mode: Mode::Mdos,
        camera: Camera { azimuth_rad: 30f64.to_radians(), elevation_rad: 20f64.to_radians(), ..Camera::default() },
        ..FrameParams::default()
    }
}

#[test]
fn an_eighth_of_the_memory_draws_close_to_the_full_volume() {
    const TEST: &str = "an_eighth_of_the_memory_draws_close_to_the_full_volume";
    let Some(mut r) = renderer(TEST) else { return };
    let volume = PhantomKind::SheppLogan.generate([128, 128, 128]);
    let tf = TransferFunction::default_for(volume.modality(), volume.value_range());
    let params = turned_view();
    let (full, resident, _) = within(&mut r, &volume, &tf, &params, None);
    let budget = resident / 8;
    let bricks = Some(Budget { bytes: budget, over: OverBudget::Bricks });
    let (bricked, used, warnings) = within(&mut r, &volume, &tf, &params, bricks);
    assert!(used <= budget && used > budget / 2, "the volume takes {used} bytes for a budget of {budget}");
    assert!(warnings.iter().any(|w| w.contains("bricks of 32³")), "{warnings:?}");

    let d = difference(&bricked, &full);
    if d.mean > 8.0 {
        let path = write_diff(TEST, &bricked, &full);
        panic!("mean |Δ| {:.2} levels over 8 (p99.9 {}); see {}", d.mean, d.p999, path.display());
    }
    assert!(d.mean > 0.0, "bricks of coarser levels cannot draw the very same image");
    eprintln!("{TEST}: {used} of {resident} bytes, mean |Δ| {:.2}, p99.9 {}", d.mean, d.p999);
}

/// `volume` drawn within `budget` (the transfer function set first, as
/// `render` does), the bytes its textures took and the upload's warnings.
fn within(
    r: &mut penumbra::render::Renderer,
    volume: &penumbra::volume::Volume,
    tf: &TransferFunction,
    params: &FrameParams,
    budget: Option<Budget>,
) -> (image::RgbaImage, u64, Vec<String>) {
    r.set_volume_budget_as(budget);
    r.set_transfer_function(tf, volume.value_range());
    let warnings = r.set_volume(volume).expect("upload");
    let image = r.render(params).expect("render").image;
    let bytes = r.volume_bytes();
    r.set_volume_budget_as(None);
    (image, bytes, warnings)
}

#[test]
fn bricks_draw_closer_to_the_full_volume_than_the_copy_that_fits_the_same_budget() {
    const TEST: &str = "bricks_draw_closer_to_the_full_volume_than_the_copy_that_fits_the_same_budget";
    let Some(mut r) = renderer(TEST) else { return };
    // Specimens in air, as micro-CT and light-sheet volumes are: the gecko
    // and the shadow scene (on a head filling its box the bricks' aprons
    // cost more than the air saves: BENCHMARKS.md).
    for (kind, dims) in [(PhantomKind::GeckoLike, [256, 256, 64]), (PhantomKind::ShadowScene, [192, 192, 192])] {
        let volume = kind.generate(dims);
        closer_than_the_copy(&mut r, &volume, &format!("{kind:?}"));
    }
}

fn closer_than_the_copy(r: &mut penumbra::render::Renderer, volume: &penumbra::volume::Volume, what: &str) {
    const TEST: &str = "bricks_draw_closer_to_the_full_volume_than_the_copy_that_fits_the_same_budget";
    let params = turned_view();
    let tfs = [
        ("default", TransferFunction::default_for(volume.modality(), volume.value_range())),
        ("bone", common::render::bone_white()),
    ];
    for (name, tf) in &tfs {
        let (full, resident, _) = within(r, volume, tf, &params, None);
        let bytes = resident / 8;
        let (bricked, used, _) = within(r, volume, tf, &params, Some(Budget { bytes, over: OverBudget::Bricks }));
        let (copy, copy_used, _) =
            within(r, volume, tf, &params, Some(Budget { bytes, over: OverBudget::Downsampled }));
        assert!(
            used <= bytes && copy_used <= bytes,
            "{what} {name}: {used} and {copy_used} bytes for a budget of {bytes}"
        );
        let (b, c) = (difference(&bricked, &full), difference(&copy, &full));
        eprintln!(
            "{TEST} {what} {name}: budget {bytes} of {resident} bytes; bricks {used} bytes, mean |Δ| {:.3} (p99.9 {}); \
             the copy {copy_used} bytes, mean |Δ| {:.3} (p99.9 {})",
            b.mean, b.p999, c.mean, c.p999
        );
        if !(b.mean <= 8.0 && b.mean < c.mean) {
            write_diff(&format!("{TEST}-{what}-{name}-bricks"), &bricked, &full);
            let path = write_diff(&format!("{TEST}-{what}-{name}-copy"), &copy, &full);
            panic!("{what} {name}: bricks mean {:.3}, the copy {:.3}; see {}", b.mean, c.mean, path.display());
        }
    }
}

#[test]
fn with_room_for_every_visible_page_bricks_draw_the_resident_image() {
    const TEST: &str = "with_room_for_every_visible_page_bricks_draw_the_resident_image";
    let Some(mut r) = renderer(TEST) else { return };
    let volume = PhantomKind::GeckoLike.generate([256, 256, 64]);
    let tf = TransferFunction::default_for(volume.modality(), volume.value_range());
    let params = FrameParams {
        width: 256,
        height: 192,
        mode: Mode::Mdos,
        camera: Camera { elevation_rad: 60f64.to_radians(), zoom: 1.5, ..Camera::default() },
        ..FrameParams::default()
    };
    let (full, resident, _) = within(&mut r, &volume, &tf, &params, None);
    // Most of the gecko's box is air: its visible pages fit in under the whole volume.
    let budget = Some(Budget { bytes: resident * 9 / 10, over: OverBudget::Bricks });
    let (bricked, used, _) = within(&mut r, &volume, &tf, &params, budget);
    assert!(used < resident / 2, "{used} of {resident} bytes");
    let d = difference(&bricked, &full);
    if d.mean > 0.01 || d.max > 1 {
        let path = write_diff(TEST, &bricked, &full);
        panic!("bricks of level 0 draw mean {:.4}, max {} levels off; see {}", d.mean, d.max, path.display());
    }
}

/// Bricks by their size on screen, streamed as the view changes: seen
/// whole in a small frame, nothing finer than a pixel is kept; zoomed in,
/// the pool's room goes to what the view shows — closer to the resident
/// image than the same budget spent evenly — and only the bricks the pool
/// lacked are uploaded; the same view again, or at half the resolution
/// (the viewer's frames while dragging), uploads nothing.
#[test]
fn bricks_stream_in_at_the_level_their_size_on_screen_needs() {
    const TEST: &str = "bricks_stream_in_at_the_level_their_size_on_screen_needs";
    let Some(mut r) = renderer(TEST) else { return };
    // The gecko seen from above, zoomed in on its middle: head and tail lie outside the view.
    let volume = PhantomKind::GeckoLike.generate([512, 512, 64]);
    let tf = TransferFunction::default_for(volume.modality(), volume.value_range());
    let top = Camera { elevation_rad: 90f64.to_radians(), ..Camera::default() };
    let small = FrameParams { width: 32, height: 32, camera: top, ..turned_view() };
    let close = FrameParams { width: 160, height: 160, camera: Camera { zoom: 5.0, ..top }, ..turned_view() };
    let (full, resident, _) = within(&mut r, &volume, &tf, &close, None);
    let budget = Some(Budget { bytes: resident / 8, over: OverBudget::Bricks });
    // The same budget planned without a view: every visible page as fine as the pool allows.
    let (even, _, _) = within(&mut r, &volume, &tf, &close, budget);

    r.set_volume_budget_as(budget);
    r.set_volume(&volume).expect("upload");
    let levels = |r: &penumbra::render::Renderer| {
        let bricks = r.resident_bricks().expect("bricks");
        (bricks.len(), bricks.iter().map(|b| b.level).min().unwrap())
    };
    r.stream_bricks(&volume, &small).expect("stream");
    let (few, finest_small) = levels(&r);
    assert!(finest_small >= 2, "a 48-pixel frame needs no brick finer than level 2: {finest_small}");
    r.render(&small).expect("render");

    let change = r.stream_bricks(&volume, &close).expect("stream").expect("new bricks for the close view");
    let (many, finest_close) = levels(&r);

    assert!(finest_close == 0 && many > few, "{few} → {many} bricks, finest level {finest_close}: {change}");
    let streamed = r.render(&close).expect("render").image;
    assert_eq!(r.stream_bricks(&volume, &close).expect("stream"), None, "the same view needs nothing new");
    // The viewer's frames while dragging: the same view at half the resolution keeps the finer bricks.
    let dragging = FrameParams { width: 80, height: 80, ..close };
    assert_eq!(r.stream_bricks(&volume, &dragging).expect("stream"), None, "an interactive frame keeps the bricks");
    assert!(r.volume_bytes() <= resident / 8, "{} bytes", r.volume_bytes());
    let (s, e) = (difference(&streamed, &full), difference(&even, &full));
    eprintln!(
        "{TEST}: streamed mean |Δ| {:.3} (p99.9 {}), even {:.3} (p99.9 {}); {change}",
        s.mean, s.p999, e.mean, e.p999
    );
    if s.mean >= e.mean {
        let path = write_diff(TEST, &streamed, &full);
        panic!("streamed {:.3} is not closer than {:.3}; see {}", s.mean, e.mean, path.display());
    }
    // Another transfer function: the bricks are chosen again for it before the next frame.
    r.set_transfer_function(&common::render::bone_white(), volume.value_range());
    assert!(r.render(&close).is_err(), "bricks chosen for the old transfer function are not drawn");
    r.stream_bricks(&volume, &close).expect("stream");
    r.render(&close).expect("drawn from the bricks chosen for bone");
    r.set_volume_budget_as(None);
}
