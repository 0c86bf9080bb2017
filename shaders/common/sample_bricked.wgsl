// Volume samples from a pool of bricks (src/render/bricks.rs): the page
// table holds, per 32³ block of the finest level, the slot and level of
// the brick that covers it, or EMPTY and a value that draws nothing. A
// level-l brick covers 2^l pages per axis with 32³ voxels that are means
// of 2^l (centred at 2^l · i + (2^l − 1) / 2 in finest indices), plus a
// one-voxel apron so that hardware trilinear filtering stays inside it.
//
// Bindings: @group(0) @binding(1) volume (the pool, texture_3d<f32>),
// @binding(5) volume_sampler (linear, clamp to edge), @binding(8) pages
// (texture_3d<u32>, RGBA32Uint). Returns texel units.

@group(0) @binding(1) var volume: texture_3d<f32>;
@group(0) @binding(5) var volume_sampler: sampler;
@group(0) @binding(8) var pages: texture_3d<u32>;

const BRICK: f32 = 32.0;
const SLOT: f32 = 34.0;
const EMPTY: u32 = 0xffffffffu;

fn sample_texel(idx: vec3<f32>) -> f32 {
    let p = clamp(idx, vec3<f32>(0.0), frame.space.volume_max.xyz);
    let page = vec3<u32>(p / BRICK);
    let entry = textureLoad(pages, page, 0);
    if (entry.w == EMPTY) {
        return bitcast<f32>(entry.x);
    }
    let side = 1u << entry.w;
    let s = f32(side);
    let origin = vec3<f32>(page - page % vec3<u32>(side)) * BRICK;
    let q = (p - vec3<f32>(0.5 * (s - 1.0)) - origin) / s;
    let texel = vec3<f32>(entry.xyz) * SLOT + vec3<f32>(1.0) + q;
    let size = vec3<f32>(textureDimensions(volume));
    return textureSampleLevel(volume, volume_sampler, (texel + vec3<f32>(0.5)) / size, 0.0).x;
}

// The surface field may come from a downsampled copy (blocks of 2f
// voxels): its scale is the ratio of the two sizes, a power of two.
fn surface_point(idx: vec3<f32>) -> vec3<f32> {
    let volume_size = frame.space.volume_max.xyz + vec3<f32>(1.0);
    let field = vec3<f32>(textureDimensions(surface));
    let s = exp2(round(log2(max(volume_size.x, max(volume_size.y, volume_size.z)) / max(field.x, max(field.y, field.z)))));
    return (idx - vec3<f32>(0.5 * (s - 1.0))) / s;
}
