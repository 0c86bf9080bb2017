//! Empty-space skipping for the CPU renderer: the volume in bricks of
//! about [`BRICK`]³ cells (fewer along coarsely sampled axes, so a brick is
//! about as deep as it is wide in mm), each with the range of stored values
//! any trilinear sample inside it can take; classified against a transfer function, a
//! brick whose whole range maps to zero opacity holds nothing to draw.
//!
//! Exact, not an approximation: a sample in a transparent brick has
//! opacity 0 and adds nothing to the colour or the occlusion buffer, so
//! skipping it leaves the image unchanged.

use crate::frame::ValueMap;
use crate::volume::{Trilinear, Voxel};
use glam::{UVec3, Vec3};
use rayon::prelude::*;
use std::sync::OnceLock;

/// Cells per brick edge along the finest axis.
pub const BRICK: usize = 8;

/// Cells per brick edge along each axis: [`BRICK`] along the finest, fewer
/// (at least 2) where voxels are longer, so that a brick of a CT with
/// 0.25 × 0.25 × 0.8 mm voxels is 2 × 2 × 2.4 mm rather than 6.4 mm deep
/// (every slice through a visible brick samples all of its pixels).
pub fn brick_size(spacing_mm: [f64; 3]) -> [usize; 3] {
    let finest = spacing_mm.iter().copied().fold(f64::INFINITY, f64::min).max(1e-12);
    spacing_mm.map(|s| ((BRICK as f64 * finest / s.max(1e-12)).round() as usize).clamp(2, BRICK))
}

/// Per brick, the least and greatest stored value of the voxels its cells
/// interpolate between (its own and the next voxel along each axis).
pub struct ValueBricks {
    /// Cells per brick edge along each axis.
    size: [usize; 3],
    /// Bricks along each axis.
    bricks: [usize; 3],
    /// The largest voxel index along each axis (samples are clamped to it).
    max_index: Vec3,
    ranges: Vec<(f32, f32)>,
}

/// Which bricks of `values` can hold a visible sample under one transfer
/// function.
pub struct Occupancy<'a> {
    values: &'a ValueBricks,
    visible: Vec<bool>,
    opaque: Opaque,
}

/// Brick `b`'s place along each axis in a grid of `bricks` (x fastest).
fn brick_coords(bricks: [usize; 3], b: usize) -> [usize; 3] {
    [b % bricks[0], (b / bricks[0]) % bricks[1], b / (bricks[0] * bricks[1])]
}

/// The first and last voxel of brick `b` of `size` cells per axis: cells
/// nb…nb+n−1 read voxels nb…nb+n, short of it at the volume's far faces
/// (`last_voxel`, per axis).
fn brick_voxels(bricks: [usize; 3], size: [usize; 3], last_voxel: [usize; 3], b: usize) -> ([usize; 3], [usize; 3]) {
    let b = brick_coords(bricks, b);
    let first = [0, 1, 2].map(|k| b[k] * size[k]);
    (first, [0, 1, 2].map(|k| (first[k] + size[k]).min(last_voxel[k])))
}

impl ValueBricks {
    pub fn of<T: Voxel>(values: &[T], dims: [usize; 3], size: [usize; 3]) -> ValueBricks {
        let bricks = [0, 1, 2].map(|k| dims[k].max(1).div_ceil(size[k]));
        let grid = Trilinear::new(values, dims);
        let last_voxel = dims.map(|d| d - 1);
        let ranges = (0..bricks[0] * bricks[1] * bricks[2])
            .into_par_iter()
            .map(|b| {
                let (first, last) = brick_voxels(bricks, size, last_voxel, b);
                grid.box_range(first, last)
            })
            .collect();
        let max_index = Vec3::new(dims[0] as f32 - 1.0, dims[1] as f32 - 1.0, dims[2] as f32 - 1.0);
        ValueBricks { size, bricks, max_index, ranges }
    }

    /// Bricks per axis.
    pub fn bricks(&self) -> [usize; 3] {
        self.bricks
    }

    /// The least and greatest stored value a sample in brick `b` (x
    /// fastest) can interpolate from.
    pub fn range(&self, b: usize) -> (f32, f32) {
        self.ranges[b]
    }

    /// Bricks of `dims` that may hold any value: nothing is ever skipped
    /// (the tests' unoptimised path).
    #[cfg(test)]
    pub fn unbounded(dims: [usize; 3]) -> ValueBricks {
        let bricks = dims.map(|d| d.max(1).div_ceil(BRICK));
        let max_index = Vec3::new(dims[0] as f32 - 1.0, dims[1] as f32 - 1.0, dims[2] as f32 - 1.0);
        let ranges = vec![(f32::NEG_INFINITY, f32::INFINITY); bricks[0] * bricks[1] * bricks[2]];
        ValueBricks { size: [BRICK; 3], bricks, max_index, ranges }
    }

    /// Classifies every brick: visible when a value in its range may be
    /// ([`Opaque::any`]).
    pub fn classify(&self, lut: &[[f32; 4]], map: &ValueMap) -> Occupancy<'_> {
        self.classify_with_margin(lut, map, 0)
    }

    /// [`ValueBricks::classify`], a brick visible also when a table entry
    /// within `margin` entries of its range has opacity: for samplers whose
    /// value may stray a rounding outside the range its voxels span (the
    /// GPU's, `render::occupancy`).
    pub fn classify_with_margin(&self, lut: &[[f32; 4]], map: &ValueMap, margin: usize) -> Occupancy<'_> {
        let opaque = Opaque::of(lut, map, margin);
        let visible = self.ranges.iter().map(|&(lo, hi)| opaque.any(lo, hi)).collect();
        Occupancy { values: self, visible, opaque }
    }
}

/// Which stored values a transfer function can show.
struct Opaque {
    /// `before[n]`: how many of the first n entries have opacity > 0.
    before: Vec<u32>,
    map: ValueMap,
    /// Entries either side of a range that count as reached too.
    margin: usize,
}

impl Opaque {
    fn of(lut: &[[f32; 4]], map: &ValueMap, margin: usize) -> Opaque {
        let mut before = Vec::with_capacity(lut.len() + 1);
        before.push(0u32);
        for entry in lut {
            before.push(before.last().unwrap() + (entry[3] > 0.0) as u32);
        }
        Opaque { before, map: *map, margin }
    }

    /// Whether a sample whose stored value lies in lo..=hi can have
    /// opacity > 0: some lookup-table entry the range reaches
    /// (interpolation included) has.
    fn any(&self, lo: f32, hi: f32) -> bool {
        let (map, entries) = (&self.map, self.before.len() - 1);
        let last = (entries - 1) as f32;
        let entry = |stored: f32| ((stored * map.slope + map.intercept - map.lut_min) * map.lut_scale).clamp(0.0, last);
        let (a, b) = (entry(lo), entry(hi));
        let (low, high) = (a.min(b), a.max(b));
        // Floor and ceiling of positions ≥ 0 by truncation (without SSE4.1
        // `floor` is a call into libm, and rays test many samples).
        let (first, below_high) = (low as usize, high as usize);
        let end = (below_high + (high > below_high as f32) as usize + 1 + self.margin).min(entries);
        self.before[end] > self.before[first.saturating_sub(self.margin)]
    }
}

impl Occupancy<'_> {
    /// Per brick (x fastest), whether a sample inside can be visible.
    pub fn visible_bricks(&self) -> &[bool] {
        &self.visible
    }

    /// The brick of the cell a trilinear sample at `idx` reads (clamped as
    /// `Trilinear::stored` clamps).
    #[cfg(test)]
    fn brick(&self, idx: Vec3) -> usize {
        let ValueBricks { size, bricks, max_index, .. } = self.values;
        let p = idx.clamp(Vec3::ZERO, *max_index);
        let b = |v: f32, k: usize| ((v as usize) / size[k]).min(bricks[k] - 1);
        let [nx, ny, _] = *bricks;
        b(p.x, 0) + nx * (b(p.y, 1) + ny * b(p.z, 2))
    }

    /// The visible parts of the line start + step · x for x in `span`, as
    /// ranges of x (see [`Occupancy::walk`]: a transparent stretch costs a
    /// step a brick, a visible brick's run may hold a pixel more at each
    /// end, whose sample is tested again).
    pub fn visible_runs(
        &self,
        start: Vec3,
        step: Vec3,
        span: std::ops::Range<u32>,
        runs: &mut Vec<std::ops::Range<u32>>,
    ) {
        runs.clear();
        self.walk_visible(start, step, span, |run| {
            match runs.last_mut() {
                Some(last) if last.end >= run.start => last.end = last.end.max(run.end),
                _ => runs.push(run),
            }
            true
        });
    }

    /// The first visible run of the line start + step · x for x in `span`
    /// (as [`Occupancy::visible_runs`], which walks on): the walk stops there.
    pub fn first_visible_run(
        &self,
        start: Vec3,
        step: Vec3,
        span: std::ops::Range<u32>,
    ) -> Option<std::ops::Range<u32>> {
        let mut first = None;
        self.walk_visible(start, step, span, |run| {
            first = Some(run);
            false
        });
        first
    }

    /// The largest stored value of `brick` (see [`Occupancy::walk`]).
    pub fn brick_max(&self, brick: usize) -> f32 {
        self.values.ranges[brick].1
    }

    /// The largest stored value of any brick: no sample exceeds it.
    pub fn max_value(&self) -> f32 {
        self.values.ranges.iter().map(|r| r.1).fold(f32::NEG_INFINITY, f32::max)
    }

    /// [`Occupancy::walk`] over the visible bricks: `visit(run)` for each.
    #[inline(always)]
    fn walk_visible(
        &self,
        start: Vec3,
        step: Vec3,
        span: std::ops::Range<u32>,
        mut visit: impl FnMut(std::ops::Range<u32>) -> bool,
    ) {
        self.walk(start, step, span, |brick| self.visible[brick], |_, run| visit(run));
    }

    /// Walks the line start + step · t for t in `span` from brick to brick
    /// (Amanatides–Woo), calling `visit(brick, run)` with the whole t of
    /// each brick it crosses that is `wanted`, in order, until `visit` says
    /// stop. Each run is widened by one at both ends, so rounding at a
    /// boundary can only give a t to two bricks, never to none. Inlined
    /// into each caller, so that its closures are too (with a fourth
    /// caller the compiler stopped inlining it into the MIP's ray walk: 3 %
    /// more instructions there).
    #[inline(always)]
    pub fn walk(
        &self,
        start: Vec3,
        step: Vec3,
        span: std::ops::Range<u32>,
        wanted: impl Fn(usize) -> bool,
        mut visit: impl FnMut(usize, std::ops::Range<u32>) -> bool,
    ) {
        if span.is_empty() {
            return;
        }
        let ValueBricks { size, bricks, max_index, .. } = self.values;
        let x0 = span.start as f32;
        let idx = start + step * x0;
        let p = idx.clamp(Vec3::ZERO, *max_index);
        let [nx, ny, _] = *bricks;
        let stride = [1isize, nx as isize, (nx * ny) as isize];
        let mut cell = [0usize; 3];
        let (mut t_next, mut t_delta, mut dir) = ([f32::INFINITY; 3], [f32::INFINITY; 3], [0isize; 3]);
        for k in 0..3 {
            let n = size[k];
            cell[k] = ((p[k] as usize) / n).min(bricks[k] - 1);
            let first = (cell[k] * n) as f32;
            if step[k] > 0.0 {
                t_next[k] = x0 + (first + n as f32 - idx[k]) / step[k];
                t_delta[k] = n as f32 / step[k];
                dir[k] = 1;
            } else if step[k] < 0.0 {
                t_next[k] = x0 + (idx[k] - first) / -step[k];
                t_delta[k] = n as f32 / -step[k];
                dir[k] = -1;
            }
        }
        let mut brick = (cell[0] + nx * (cell[1] + ny * cell[2])) as isize;
        let mut t = x0;
        let end = span.end as f32;
        while t < end {
            // The axis whose boundary comes first (the lowest on ties).
            let k = match (t_next[0] <= t_next[1], t_next[0] <= t_next[2], t_next[1] <= t_next[2]) {
                (true, true, _) => 0,
                (false, _, true) => 1,
                _ => 2,
            };
            let exit = t_next[k].min(end);
            if wanted(brick as usize) {
                let a = ((t - 1.0).max(x0) as u32).max(span.start);
                let b = ((exit + 2.0).min(end) as u32).min(span.end);
                if !visit(brick as usize, a..b) {
                    return;
                }
            }
            if exit >= end {
                return;
            }
            // Into the next brick along axis k; past the grid's last brick
            // the clamped samples stay in it.
            let next = cell[k] as isize + dir[k];
            if next < 0 || next >= bricks[k] as isize {
                t_next[k] = f32::INFINITY;
            } else {
                cell[k] = next as usize;
                brick += dir[k] * stride[k];
                t_next[k] += t_delta[k];
            }
            t = exit;
        }
    }

    /// The index-space boxes of the visible bricks: every sample that reads
    /// a brick's cells lies in its box (its cells, a voxel of margin).
    pub fn visible_boxes(&self) -> impl Iterator<Item = (Vec3, Vec3)> + '_ {
        let ValueBricks { size, bricks, .. } = self.values;
        let size = Vec3::new(size[0] as f32, size[1] as f32, size[2] as f32);
        self.visible.iter().enumerate().filter(|(_, v)| **v).map(move |(b, _)| {
            let [bx, by, bz] = brick_coords(*bricks, b);
            let c = Vec3::new(bx as f32, by as f32, bz as f32) * size;
            (c - 1.0, c + size + 1.0)
        })
    }

    /// Whether a sample at `idx` can have opacity > 0 (the tests'
    /// unoptimised path; the renderer samples the visible runs instead).
    #[cfg(test)]
    pub fn visible(&self, idx: Vec3) -> bool {
        self.visible[self.brick(idx)]
    }
}

/// Groups of cells per brick edge, at most: which groups of a brick may
/// show fits a 64-bit mask (bit gx + 4 (gy + 4 gz)).
const GROUPS: usize = 4;

/// The visible bricks' cells in groups of up to [`GROUPS`] per axis (2³
/// cells in a brick of 8³), and which groups may show, each brick's found
/// when a ray first asks: a ray is tested against the cells it crosses,
/// not against its bricks' boxes, which hold far more — a group's mask
/// first (a bit), then the cell's own eight voxels. (Groups alone ended the
/// head's pass 20 slices later; cells alone cost as much again in tests.)
pub struct Groups<'o, 'a> {
    occupancy: &'o Occupancy<'a>,
    /// Cells per group along each axis.
    size: [usize; 3],
    /// Per axis and cell: its brick's part of the brick index, and its
    /// group's part of the bit.
    brick_part: [Vec<u32>; 3],
    group_part: [Vec<u8>; 3],
    masks: Vec<OnceLock<u64>>,
}

impl<'o, 'a> Groups<'o, 'a> {
    pub fn of(occupancy: &'o Occupancy<'a>) -> Groups<'o, 'a> {
        let ValueBricks { size: brick, bricks, max_index, .. } = occupancy.values;
        let size = brick.map(|n| n.div_ceil(GROUPS));
        let stride = [1, bricks[0], bricks[0] * bricks[1]];
        let cells = |k: usize| 0..max_index[k] as usize + 1;
        let brick_part = [0, 1, 2].map(|k| cells(k).map(|c| ((c / brick[k]) * stride[k]) as u32).collect());
        let group_part = [0, 1, 2].map(|k| {
            let shift = [1, GROUPS, GROUPS * GROUPS][k];
            cells(k).map(|c| ((c % brick[k]) / size[k] * shift) as u8).collect()
        });
        let masks = (0..occupancy.visible.len()).map(|_| OnceLock::new()).collect();
        Groups { occupancy, size, brick_part, group_part, masks }
    }

    /// The first x in `span` whose point start + step · x may show: of the
    /// cells of the points within `margin` (index units, each axis, < ½) of
    /// it, one lies in a visible group. Walks the visible bricks' runs (see
    /// [`Occupancy::walk`]); `range` gives the least and greatest stored
    /// value of a box of voxels (first and last corner).
    pub fn first_shown(
        &self,
        (start, step, span): (Vec3, Vec3, std::ops::Range<u32>),
        margin: f32,
        range: impl Fn([usize; 3], [usize; 3]) -> (f32, f32),
    ) -> Option<u32> {
        let o = self.occupancy;
        let max = o.values.max_index;
        let mut first = None;
        o.walk_visible(start, step, span, |run| {
            first = run.into_iter().find(|&x| {
                let p = (start + step * x as f32).clamp(Vec3::ZERO, max);
                // Truncation is floor: p ≥ 0.
                let cell = p.as_uvec3();
                let f = p - cell.as_vec3();
                if f.min_element() >= margin && f.max_element() <= 1.0 - margin {
                    return self.cell_may_show(cell, &range);
                }
                // Near a cell's face: the cells on both sides.
                let lo = (p - margin).max(Vec3::ZERO).as_uvec3();
                let hi = (p + margin).min(max).as_uvec3();
                (lo.z..hi.z + 1).any(|z| {
                    (lo.y..hi.y + 1).any(|y| (lo.x..hi.x + 1).any(|x| self.cell_may_show(UVec3::new(x, y, z), &range)))
                })
            });
            first.is_none()
        });
        first
    }

    /// Whether a sample in cell `c` may show: its brick is visible, its
    /// group in the brick's mask, and the range of its voxels one the
    /// transfer function shows.
    fn cell_may_show(&self, c: UVec3, range: &impl Fn([usize; 3], [usize; 3]) -> (f32, f32)) -> bool {
        let [x, y, z] = c.to_array().map(|v| v as usize);
        let brick = (self.brick_part[0][x] + self.brick_part[1][y] + self.brick_part[2][z]) as usize;
        self.occupancy.visible[brick]
            && {
                let bit = self.group_part[0][x] + self.group_part[1][y] + self.group_part[2][z];
                let mask = *self.masks[brick].get_or_init(|| self.mask(brick, range));
                mask >> bit & 1 == 1
            }
            && {
                // The cell's own voxels, in a group that may show.
                let max = self.occupancy.values.max_index;
                let last = [(x + 1).min(max.x as usize), (y + 1).min(max.y as usize), (z + 1).min(max.z as usize)];
                let (lo, hi) = range([x, y, z], last);
                self.occupancy.opaque.any(lo, hi)
            }
    }

    /// Which groups of `brick`'s cells may hold a sample that shows: the
    /// range of each group's voxels (its cells' and the next along each
    /// axis; `range` gives a box's, first and last corner) is one the
    /// transfer function shows ([`Opaque::any`]).
    fn mask(&self, brick: usize, range: &impl Fn([usize; 3], [usize; 3]) -> (f32, f32)) -> u64 {
        let ValueBricks { size: cells, bricks, max_index, .. } = self.occupancy.values;
        let last_voxel = max_index.to_array().map(|m| m as usize);
        let (origin, last) = brick_voxels(*bricks, *cells, last_voxel, brick);
        let size = self.size;
        let groups = [0, 1, 2].map(|k| (origin[k] + cells[k] - 1).min(last[k]).saturating_sub(origin[k]) / size[k] + 1);
        let mut mask = 0;
        for gz in 0..groups[2] {
            for gy in 0..groups[1] {
                for gx in 0..groups[0] {
                    let g = [gx, gy, gz];
                    let first = [0, 1, 2].map(|k| origin[k] + g[k] * size[k]);
                    let (lo, hi) = range(first, [0, 1, 2].map(|k| (first[k] + size[k]).min(last[k])));
                    if self.occupancy.opaque.any(lo, hi) {
                        mask |= 1 << (gx + GROUPS * (gy + GROUPS * gz));
                    }
                }
            }
        }
        mask
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn map() -> ValueMap {
        ValueMap { slope: 1.0, intercept: 0.0, lut_min: 0.0, lut_scale: 1.0 }
    }

    #[test]
    fn a_brick_is_visible_when_its_range_reaches_an_opaque_entry() {
        // 16³ voxels: two bricks per axis; value 100 only at voxel (12, 3, 3).
        let dims = [16, 16, 16];
        let mut values = vec![0u8; 16 * 16 * 16];
        values[12 + 16 * (3 + 16 * 3)] = 100;
        let bricks = ValueBricks::of(&values, dims, [BRICK; 3]);
        let mut lut = vec![[1.0, 1.0, 1.0, 0.0]; 256];
        lut[100][3] = 0.5;
        let occ = bricks.classify(&lut, &map());
        assert!(occ.visible(Vec3::new(12.0, 3.0, 3.0)));
        assert!(!occ.visible(Vec3::new(3.0, 3.0, 3.0)), "brick 0 never reads voxel 12");
        assert!(!occ.visible(Vec3::new(12.0, 12.0, 12.0)));
        assert_eq!(occ.brick_max(occ.brick(Vec3::new(9.0, 1.0, 7.5))), 100.0);
        // Interpolation reaches values between entries: 99.5 reads entries 99 and 100.
        let mut lut = vec![[1.0, 1.0, 1.0, 0.0]; 256];
        lut[50][3] = 1.0;
        assert!(bricks.classify(&lut, &map()).visible(Vec3::new(12.0, 3.0, 3.0)), "0…100 spans entry 50");
        assert!(!bricks.classify(&lut, &map()).visible(Vec3::new(1.0, 1.0, 1.0)));
    }

    #[test]
    fn runs_are_the_visible_pixels_along_a_line() {
        // 64 voxels along x, visible only where x ≥ 40 (bricks 5…7).
        let dims = [64, 4, 4];
        let values: Vec<u8> = (0..64 * 16).map(|n| if n % 64 >= 41 { 200 } else { 0 }).collect();
        let mut lut = vec![[0.0; 4]; 256];
        lut[200][3] = 1.0;
        let bricks = ValueBricks::of(&values, dims, [BRICK; 3]);
        let occ = bricks.classify(&lut, &map());
        for (start, step) in [
            (Vec3::new(-0.5, 1.0, 1.0), Vec3::new(0.37, 0.0, 0.01)),
            (Vec3::new(63.4, 2.0, 0.5), Vec3::new(-0.61, 0.02, 0.0)),
            (Vec3::new(3.0, 0.0, 0.0), Vec3::new(1.0, 0.0, 0.0)),
        ] {
            let mut runs = Vec::new();
            occ.visible_runs(start, step, 0..200, &mut runs);
            let in_runs = |x: u32| runs.iter().any(|r| r.contains(&x));
            // Every visible pixel is in a run; runs hold at most a pixel or
            // two beside a brick boundary more.
            for x in 0..200 {
                let visible = |x: u32| occ.visible(start + step * x as f32);
                assert!(!visible(x) || in_runs(x), "{start} + {step}·x: pixel {x} missing from {runs:?}");
                let near_visible = (x.saturating_sub(2)..=(x + 2).min(199)).any(visible);
                assert!(
                    !in_runs(x) || near_visible,
                    "{start} + {step}·x: pixel {x} in {runs:?} far from any visible one"
                );
            }
            assert!(runs.windows(2).all(|w| w[0].end < w[1].start), "merged: {runs:?}");
        }
    }

    #[test]
    fn bricks_are_about_as_deep_as_they_are_wide() {
        assert_eq!(brick_size([0.25, 0.25, 0.8]), [8, 8, 3]);
        assert_eq!(brick_size([1.0, 1.0, 1.0]), [8, 8, 8]);
        assert_eq!(brick_size([0.5, 5.0, 1.0]), [8, 2, 4]);
        // Anisotropic bricks: a bright voxel at z = 4 is read by brick 1 of size 3 (cells 3…5), not brick 0.
        let dims = [8, 8, 12];
        let mut values = vec![0u8; 8 * 8 * 12];
        values[8 * 8 * 4] = 9;
        let mut lut = vec![[0.0; 4]; 256];
        lut[9][3] = 1.0;
        let bricks = ValueBricks::of(&values, dims, [8, 8, 3]);
        let occ = bricks.classify(&lut, &map());
        assert!(occ.visible(Vec3::new(0.0, 0.0, 3.5)) && occ.visible(Vec3::new(0.0, 0.0, 4.5)));
        assert!(!occ.visible(Vec3::new(0.0, 0.0, 1.0)) && !occ.visible(Vec3::new(0.0, 0.0, 7.0)));
    }

    #[test]
    fn a_margin_reaches_the_entries_beside_the_range() {
        // Every voxel 100: entry 100 transparent, 101 and 99 opaque in turn.
        let values = vec![100u8; 512];
        let bricks = ValueBricks::of(&values, [8, 8, 8], [BRICK; 3]);
        for beside in [99, 101] {
            let mut lut = vec![[0.0; 4]; 256];
            lut[beside][3] = 1.0;
            assert!(!bricks.classify(&lut, &map()).visible_bricks()[0], "entry {beside}, no margin");
            assert!(bricks.classify_with_margin(&lut, &map(), 1).visible_bricks()[0], "entry {beside}, margin 1");
        }
    }

    #[test]
    fn the_apron_covers_the_next_voxel() {
        // A bright voxel at x = 8 is read by the cells at x = 7 (brick 0).
        let dims = [16, 1, 1];
        let mut values = vec![0u16; 16];
        values[8] = 1000;
        let bricks = ValueBricks::of(&values, dims, [BRICK; 3]);
        let mut lut = vec![[0.0; 4]; 1001];
        lut[1000][3] = 1.0;
        let occ = bricks.classify(&lut, &map());
        assert!(occ.visible(Vec3::new(7.5, 0.0, 0.0)) && occ.visible(Vec3::new(8.5, 0.0, 0.0)));
    }

    #[test]
    fn a_negative_slope_swaps_the_range() {
        let dims = [8, 8, 8];
        let values = vec![10i16; 512];
        let bricks = ValueBricks::of(&values, dims, [BRICK; 3]);
        let mut lut = vec![[0.0; 4]; 256];
        lut[245][3] = 1.0; // physical 255 − 10
        let m = ValueMap { slope: -1.0, intercept: 255.0, lut_min: 0.0, lut_scale: 1.0 };
        assert!(bricks.classify(&lut, &m).visible(Vec3::splat(3.0)));
    }
}
