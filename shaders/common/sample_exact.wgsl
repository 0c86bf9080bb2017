// Volume samples from exact texel loads, interpolated trilinearly in the
// shader, clamped at the edges: for adapters that cannot filter the
// volume's format (no 16-bit normalised or filterable float textures).
//
// Bindings: @group(0) @binding(1) volume (VOLUME_TEXTURE: texture_3d<f32>,
// <u32> or <i32> by voxel type). Returns texel units (stored values).

@group(0) @binding(1) var volume: VOLUME_TEXTURE;

fn load_texel(p: vec3<i32>) -> f32 {
    return f32(textureLoad(volume, p, 0).x);
}

fn sample_texel(idx: vec3<f32>) -> f32 {
    let p = clamp(idx, vec3<f32>(0.0), frame.space.volume_max.xyz);
    let i0 = floor(p);
    let f = p - i0;
    let a = vec3<i32>(i0);
    let b = vec3<i32>(min(i0 + vec3<f32>(1.0), frame.space.volume_max.xyz));
    let c00 = mix(load_texel(vec3<i32>(a.x, a.y, a.z)), load_texel(vec3<i32>(b.x, a.y, a.z)), f.x);
    let c10 = mix(load_texel(vec3<i32>(a.x, b.y, a.z)), load_texel(vec3<i32>(b.x, b.y, a.z)), f.x);
    let c01 = mix(load_texel(vec3<i32>(a.x, a.y, b.z)), load_texel(vec3<i32>(b.x, a.y, b.z)), f.x);
    let c11 = mix(load_texel(vec3<i32>(a.x, b.y, b.z)), load_texel(vec3<i32>(b.x, b.y, b.z)), f.x);
    return mix(mix(c00, c10, f.y), mix(c01, c11, f.y), f.z);
}

// Where `idx` lies among the surface field's blocks (2 voxels each).
fn surface_point(idx: vec3<f32>) -> vec3<f32> {
    return idx * 0.5 - vec3<f32>(0.25);
}
