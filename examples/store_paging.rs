//! What paging through a store's axial slices costs the viewer's slice
//! views (BENCHMARKS.md, "Volumes beyond memory"): each plane read from the
//! finest level through the block cache and resliced, as the render thread
//! does. A benchmark, not a test.
//!
//! `cargo run --release --example store_paging -- STORE [SLICES]`

use penumbra::io::LoadOptions;
use penumbra::io::omezarr::{CachedStore, Location, Store};
use penumbra::mpr::{Orientation, ResliceRequest, SliceGeometry, reslice};
use std::time::Instant;

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let path = args.next().ok_or_else(|| anyhow::anyhow!("give a store: store_paging STORE [SLICES]"))?;
    let slices: usize = args.next().map_or(Ok(64), |n| n.parse())?;
    let options = LoadOptions::default();
    let location = match path.starts_with("http") {
        true => Location::Url(path.clone()),
        false => Location::Folder(path.clone().into()),
    };
    let cached = CachedStore::new(Store::open(&location, &options)?, &options, 512 << 20);
    let (dims, world) = (cached.levels()[0].dims, cached.world_from_index(0));
    let step = world.matrix3.z_axis;
    let first = world.transform_point3(glam::DVec3::new(dims[0] as f64, dims[1] as f64, dims[2] as f64) * 0.5 - 0.5);
    let mut times = Vec::new();
    for k in 0..slices {
        let through = first + step * k as f64;
        let start = Instant::now();
        let (part, level) = cached
            .plane(through, Orientation::Axial.normal(), 0.0, 1)
            .ok_or_else(|| anyhow::anyhow!("the plane misses the store or does not fit the cache"))??;
        let geometry = SliceGeometry::fit(Orientation::Axial, through, dims, world, (512, 512));
        let request = ResliceRequest { geometry, slab: None, clipping: Default::default() };
        let values = reslice(&part, &request);
        times.push(start.elapsed().as_secs_f64() * 1000.0);
        assert_eq!(level, 0);
        std::hint::black_box(values);
    }
    let cold = times[0];
    let mut warm = times[1..].to_vec();
    warm.sort_by(f64::total_cmp);
    let median = warm.get(warm.len() / 2).copied().unwrap_or(f64::NAN);
    let max = warm.last().copied().unwrap_or(f64::NAN);
    println!(
        "{path}: {}×{}×{}, {slices} axial slices at 512²: first {cold:.1} ms, then median {median:.1} ms, max {max:.1} ms; {} blocks decoded, {} cached",
        dims[0],
        dims[1],
        dims[2],
        cached.blocks_decoded(),
        penumbra::io::human_bytes(cached.cached_bytes())
    );
    Ok(())
}
