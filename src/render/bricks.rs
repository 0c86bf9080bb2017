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
//! goes where there is something to see. Across a brick border the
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
/// visible children are in. Each page reads the finest brick that covers it.
pub fn plan(visibility: &Visibility, slots: usize) -> Plan {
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
        let plan = plan(&v, 1000);
        assert_eq!(plan.bricks.len(), 16, "the 16 pages of the first layer: {:?}", plan.bricks);
        assert!(plan.bricks.iter().all(|b| b.level == 0));
        // The second layer holds nothing visible: no brick covers it.
        assert!(plan.table[16..].iter().all(Option::is_none));
    }

    #[test]
    fn a_small_pool_refines_as_far_as_it_holds() {
        let v = all([8, 8, 8], |_| true);
        for slots in [1, 8, 20, 64, 100, 512] {
            let plan = plan(&v, slots);
            assert!(plan.bricks.len() <= slots, "{slots}: {}", plan.bricks.len());
            // Coarsest first: the pages' levels differ by one at most.
            let levels = page_levels(&plan, &v);
            let (lo, hi) = (levels.iter().min().unwrap(), levels.iter().max().unwrap());
            assert!(hi - lo <= 1, "{slots}: levels {lo}..{hi}");
        }
        assert_eq!(plan(&v, 1).bricks, [Brick { level: 3, origin: [0; 3] }]);
        assert_eq!(page_levels(&plan(&v, 8), &v), vec![2; 512], "the root given back for its 8 children");
        assert_eq!(page_levels(&plan(&v, 512), &v), vec![0; 512]);
        assert_eq!(plan(&v, 0).bricks, []);
    }

    #[test]
    fn transparent_space_leaves_room_for_detail() {
        // Visible pages in one layer only: 64 slots hold them all at the finest level.
        let v = all([8, 8, 8], |p| p[2] == 3);
        let plan = plan(&v, 64);
        assert_eq!(page_levels(&plan, &v), vec![0; 64]);
        assert_eq!(plan.bricks.len(), 64, "{:?}", plan.bricks);
    }
}
