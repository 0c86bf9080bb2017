//! Bricked multi-resolution residency: a volume larger than its GPU
//! budget drawn from a pool of bricks, each [`BRICK`]³ voxels of one level
//! of the volume's pyramid (level l: means of 2ˡ voxels per axis, as
//! `Volume::downsampled`) with a one-voxel apron, and a page table with an
//! entry per [`BRICK`]³ block of the finest level saying which brick (slot,
//! level) holds it — or that nothing there can be seen under the transfer
//! function, with a value that draws nothing.
//!
//! The plan (pure, tested here) starts from one brick for the whole volume
//! and refines visible bricks into their eight children, coarsest first,
//! while the pool has room: transparent space costs nothing, so the budget
//! goes where there is something to see; and for a frame, no brick finer
//! than its projected size needs ([`needed_level`]: voxels no larger than a
//! pixel, nothing finer off the canvas), so the budget goes where the view
//! looks. Across a brick border the
//! samples come from different levels; MDOS's opacity buffer lies in screen
//! space and blurs across them unchanged (no seams).

use crate::reference::ValueBricks;
use std::collections::BinaryHeap;

/// Finest-level voxels per brick edge (and per page-table entry).
pub const BRICK: usize = 32;
/// Pool texels per slot edge: the brick and a one-voxel apron each side.
pub const SLOT: usize = BRICK + 2;
/// Page-table `level` of a page with nothing visible.
pub const EMPTY: u32 = u32::MAX;

/// A resident brick: `level`, covering the pages `origin .. origin + 2^level`
/// per axis (aligned to multiples of 2^level).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub struct Brick {
    pub level: u32,
    pub origin: [usize; 3],
}

/// Which bricks are resident and the page table that finds them.
#[derive(Debug, PartialEq)]
pub struct Plan {
    /// Pages per axis: ⌈dims / BRICK⌉.
    pub pages: [usize; 3],
    /// Slot n holds `bricks[n]`.
    pub bricks: Vec<Brick>,
    /// Per page (x fastest): the slot and level of its brick, or `None`
    /// where nothing is visible.
    pub table: Vec<Option<(usize, u32)>>,
}

/// Per page, whether any sample inside can be visible (from [`ValueBricks`]
/// of `BRICK`-cell bricks classified against the transfer function).
pub struct Visibility {
    pub pages: [usize; 3],
    pub visible: Vec<bool>,
}

impl Visibility {
    fn page(&self, p: [usize; 3]) -> bool {
        self.visible[p[0] + self.pages[0] * (p[1] + self.pages[1] * p[2])]
    }
}

fn children(b: Brick, pages: [usize; 3]) -> impl Iterator<Item = Brick> {
    let half = 1usize << (b.level - 1);
    (0..8).filter_map(move |c| {
        let origin: [usize; 3] = std::array::from_fn(|a| b.origin[a] + if c & (1 << a) != 0 { half } else { 0 });
        (origin.iter().zip(pages).all(|(o, n)| *o < n)).then_some(Brick { level: b.level - 1, origin })
    })
}

/// The bricks to keep within `slots`: from one brick for the whole
/// volume, visible children added one slot at a time, coarsest first (ties:
/// the one with more visible pages), a parent given back once all its
/// visible children are in; a brick at or below the level `need` asks for
/// it keeps no children. Each page reads the finest brick that covers it.
pub fn plan(visibility: &Visibility, slots: usize, need: impl Fn(Brick) -> u32) -> Plan {
    let pages = visibility.pages;
    let top = pages.iter().map(|&p| p.next_power_of_two().trailing_zeros()).max().unwrap_or(0);
    let root = Brick { level: top, origin: [0; 3] };
    let weight = |b: Brick| {
        let side = 1usize << b.level;
        let range = |a: usize| b.origin[a]..(b.origin[a] + side).min(pages[a]);
        let mut n = 0;
        for z in range(2) {
            for y in range(1) {
                n += range(0).filter(|&x| visibility.page([x, y, z])).count();
            }
        }
        n
    };
    // The children worth a slot: those with a visible page inside.
    let visible_children = |b: Brick| -> Vec<Brick> {
        match b.level {
            0 => Vec::new(),
            l if l <= need(b) => Vec::new(),
            _ => children(b, pages).filter(|&c| weight(c) > 0).collect(),
        }
    };
    // Per resident brick: how many of its children are worth a slot, how many are in (or were, and gave way to theirs).
    let mut resident: std::collections::BTreeMap<Brick, (usize, usize)> = std::collections::BTreeMap::new();
    let mut candidates = BinaryHeap::new();
    if weight(root) > 0 && slots > 0 {
        let first = visible_children(root);
        resident.insert(root, (first.len(), 0));
        candidates.extend(first.into_iter().map(|c| (c.level, weight(c), c, root)));
    }
    let mut used = resident.len();
    while let Some((_, _, brick, parent)) = candidates.pop() {
        // A parent all of whose children worth a slot are in has no page
        // left to serve: its last child takes its slot.
        let completes = resident.get(&parent).is_some_and(|&(needed, added)| added + 1 == needed);
        if used >= slots && !completes {
            continue;
        }
        let grandchildren = visible_children(brick);
        candidates.extend(grandchildren.iter().map(|&c| (c.level, weight(c), c, brick)));
        resident.insert(brick, (grandchildren.len(), 0));
        used += 1;
        if let Some((_, added)) = resident.get_mut(&parent) {
            *added += 1;
        }
        if completes {
            resident.remove(&parent);
            used -= 1;
        }
    }
    let bricks: Vec<Brick> = resident.into_keys().collect();
    let mut table: Vec<Option<(usize, u32)>> = vec![None; pages[0] * pages[1] * pages[2]];
    // Coarse bricks first, finer ones over them.
    let mut order: Vec<usize> = (0..bricks.len()).collect();
    order.sort_by_key(|&n| std::cmp::Reverse(bricks[n].level));
    for slot in order {
        let b = bricks[slot];
        let side = 1usize << b.level;
        for z in b.origin[2]..(b.origin[2] + side).min(pages[2]) {
            for y in b.origin[1]..(b.origin[1] + side).min(pages[1]) {
                for x in b.origin[0]..(b.origin[0] + side).min(pages[0]) {
                    table[x + pages[0] * (y + pages[1] * z)] = Some((slot, b.level));
                }
            }
        }
    }
    Plan { pages, bricks, table }
}

/// The coarsest level whose voxels still look no larger than a pixel of
/// `frame` where brick `b` lies (a volume of `dims` finest voxels): finer
/// ones would add nothing the frame shows. Outside the view a brick needs
/// nothing finer than itself (its shadows are soft); with the eye inside
/// it, the finest.
pub fn needed_level(frame: &crate::frame::FramePlan, dims: [usize; 3], b: Brick) -> u32 {
    use glam::Vec3;
    let view_from_index = frame.index_from_view.inverse();
    let side = (BRICK << b.level) as f32;
    let lo = Vec3::from(b.origin.map(|o| (o * BRICK) as f32)) - 0.5;
    let hi = (lo + side).min(Vec3::from(dims.map(|d| d as f32)) - 0.5);
    let (mut near, mut p0, mut p1) = (f64::INFINITY, glam::DVec2::INFINITY, glam::DVec2::NEG_INFINITY);
    for c in 0..8 {
        let pick = |bit: u32, a: f32, b: f32| if c & bit == 0 { a } else { b };
        let idx = Vec3::new(pick(1, lo.x, hi.x), pick(2, lo.y, hi.y), pick(4, lo.z, hi.z));
        let v = view_from_index.transform_point3(idx).as_dvec3();
        near = near.min(-v.z);
        let p = frame.canvas.pixel_of(v);
        (p0, p1) = (p0.min(p), p1.max(p));
    }
    if frame.perspective() && near <= 1e-6 {
        return 0;
    }
    // Outside the view (the canvas reaches beyond it for the occlusion).
    let shown = &frame.shown;
    if p1.x < shown.x0 as f64 || p1.y < shown.y0 as f64 || p0.x > shown.x1 as f64 || p0.y > shown.y1 as f64 {
        return b.level;
    }
    let depth = if frame.perspective() { near } else { 1.0 };
    let pixel = 2.0 * frame.canvas.half_height * depth / frame.canvas.height as f64;
    // The finest voxel's longest edge in view units.
    let m = glam::Mat3::from_mat4(view_from_index);
    let voxel = [m.x_axis, m.y_axis, m.z_axis].iter().map(|a| a.length() as f64).fold(0.0, f64::max);
    let ratio = pixel / voxel.max(1e-12);
    if ratio < 2.0 { 0 } else { (ratio.log2().floor() as u32).min(b.level) }
}

/// Page visibility of a volume under a transfer function's lookup table.
pub fn visibility(values: &ValueBricks, lut: &[[f32; 4]], map: &crate::frame::ValueMap) -> Visibility {
    let occupancy = values.classify(lut, map);
    Visibility { pages: values.bricks(), visible: occupancy.visible_bricks().to_vec() }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn all(pages: [usize; 3], visible: impl Fn([usize; 3]) -> bool) -> Visibility {
        let mut v = Vec::new();
        for z in 0..pages[2] {
            for y in 0..pages[1] {
                for x in 0..pages[0] {
                    v.push(visible([x, y, z]));
                }
            }
        }
        Visibility { pages, visible: v }
    }

    /// The level each visible page is drawn from.
    fn page_levels(plan: &Plan, v: &Visibility) -> Vec<u32> {
        plan.table
            .iter()
            .zip(&v.visible)
            .filter(|(_, vis)| **vis)
            .map(|(e, _)| e.expect("a visible page has a brick").1)
            .collect()
    }

    #[test]
    fn room_enough_keeps_every_visible_page_at_the_finest_level() {
        let v = all([4, 4, 2], |p| p[2] == 0);
        let plan = plan(&v, 1000, |_| 0);
        assert_eq!(plan.bricks.len(), 16, "the 16 pages of the first layer: {:?}", plan.bricks);
        assert!(plan.bricks.iter().all(|b| b.level == 0));
        // The second layer holds nothing visible: no brick covers it.
        assert!(plan.table[16..].iter().all(Option::is_none));
    }

    #[test]
    fn a_small_pool_refines_as_far_as_it_holds() {
        let v = all([8, 8, 8], |_| true);
        for slots in [1, 8, 20, 64, 100, 512] {
            let plan = plan(&v, slots, |_| 0);
            assert!(plan.bricks.len() <= slots, "{slots}: {}", plan.bricks.len());
            // Coarsest first: the pages' levels differ by one at most.
            let levels = page_levels(&plan, &v);
            let (lo, hi) = (levels.iter().min().unwrap(), levels.iter().max().unwrap());
            assert!(hi - lo <= 1, "{slots}: levels {lo}..{hi}");
        }
        assert_eq!(plan(&v, 1, |_| 0).bricks, [Brick { level: 3, origin: [0; 3] }]);
        assert_eq!(page_levels(&plan(&v, 8, |_| 0), &v), vec![2; 512], "the root given back for its 8 children");
        assert_eq!(page_levels(&plan(&v, 512, |_| 0), &v), vec![0; 512]);
        assert_eq!(plan(&v, 0, |_| 0).bricks, []);
    }

    /// A brick keeps no children finer than the level asked for: a need
    /// of 2 everywhere stops at level 2 with room to spare; a need that
    /// differs by place refines only where it is finer.
    #[test]
    fn no_brick_is_finer_than_its_need() {
        let v = all([8, 8, 8], |_| true);
        let coarse = plan(&v, 512, |_| 2);
        assert_eq!(page_levels(&coarse, &v), vec![2; 512]);
        assert_eq!(coarse.bricks.len(), 8);
        // Fine (level 0) in the half x < 4, as coarse as can be elsewhere.
        let half = plan(&v, 512, |b| if b.origin[0] < 4 { 0 } else { b.level });
        let levels = page_levels(&half, &v);
        let at = |x: usize, y: usize, z: usize| levels[x + 8 * (y + 8 * z)];
        assert_eq!((at(0, 0, 0), at(3, 7, 7)), (0, 0));
        assert_eq!((at(4, 0, 0), at(7, 7, 7)), (2, 2), "the root's children beyond x = 4 are not refined");
    }

    /// The frame's needs: a volume seen whole at about a voxel per pixel
    /// needs the finest level; in a tenth of the pixels, level 2; zoomed
    /// in, a brick off the canvas nothing finer than itself.
    #[test]
    fn a_brick_needs_the_level_whose_voxels_are_a_pixel() {
        use crate::frame::{FrameParams, FramePlan, VolumeGeometry};
        let dims = [256, 256, 256];
        let volume = crate::volume::Volume::axis_aligned(
            dims,
            crate::volume::VoxelData::U8(vec![0; 256 * 256 * 256]),
            glam::DVec3::ONE,
            glam::DVec3::ZERO,
        )
        .unwrap();
        let geometry = VolumeGeometry::of(&volume);
        let frame = |size: u32, zoom: f64| {
            let mut params = FrameParams { width: size, height: size, ..Default::default() };
            params.camera.zoom = zoom;
            FramePlan::new(&geometry, &params)
        };
        let brick = Brick { level: 3, origin: [0, 0, 0] }; // the whole volume
        let level = |f: &FramePlan| needed_level(f, dims, brick);
        assert_eq!(level(&frame(1024, 1.0)), 0);
        assert_eq!(level(&frame(100, 1.0)), 2, "a ~443-voxel view in 100 pixels: about 4 voxels a pixel");
        // Zoomed in 8×: a corner brick lies off the canvas, one at the centre needs the finest.
        let corner = Brick { level: 1, origin: [0, 0, 0] };
        assert_eq!(needed_level(&frame(100, 8.0), dims, corner), 1);
        assert_eq!(needed_level(&frame(100, 8.0), dims, Brick { level: 1, origin: [2, 2, 2] }), 0);
    }

    #[test]
    fn transparent_space_leaves_room_for_detail() {
        // Visible pages in one layer only: 64 slots hold them all at the finest level.
        let v = all([8, 8, 8], |p| p[2] == 3);
        let plan = plan(&v, 64, |_| 0);
        assert_eq!(page_levels(&plan, &v), vec![0; 64]);
        assert_eq!(plan.bricks.len(), 64, "{:?}", plan.bricks);
    }
}
