// MPR reslice: one invocation per pixel samples the slab across the plane
// (trilinear, physical units) and combines it. Mirrors `src/mpr/reslice.rs`
// (`pixel`); needs `sample_texel` (sample_filtered.wgsl or sample_exact.wgsl),
// which reads `frame.space.volume_max`, and common/space.wgsl.

struct Reslice {
    // Index point of pixel (0, 0)'s first slab sample, and the steps per
    // pixel right, per pixel down and per slab sample.
    origin: vec4<f32>,
    step_x: vec4<f32>,
    step_y: vec4<f32>,
    step_t: vec4<f32>,
    // x: slope (texel units → physical), y: intercept.
    value_map: vec4<f32>,
    // width, height, slab samples, slab mode (0 mip, 1 minip, 2 mean).
    size: vec4<u32>,
    // The volume's box and clip half-spaces (common/space.wgsl).
    space: Space,
}

@group(0) @binding(0) var<uniform> frame: Reslice;
// Per pixel: the value and the coverage (0 outside, 1 kept, 2 clipped).
@group(0) @binding(7) var<storage, read_write> out_samples: array<vec2<f32>>;

fn sample_point(x: u32, y: u32, i: f32) -> vec3<f32> {
    return frame.origin.xyz + frame.step_x.xyz * f32(x) + frame.step_y.xyz * f32(y) + frame.step_t.xyz * i;
}

@compute @workgroup_size(8, 8)
fn cs_reslice(@builtin(global_invocation_id) id: vec3<u32>) {
    if (id.x >= frame.size.x || id.y >= frame.size.y) {
        return;
    }
    var acc = 0.0;
    var count = 0u;
    for (var i = 0u; i < frame.size.z; i = i + 1u) {
        let idx = sample_point(id.x, id.y, f32(i));
        if (!inside_volume(idx)) {
            continue;
        }
        let v = sample_texel(idx) * frame.value_map.x + frame.value_map.y;
        if (count == 0u) {
            acc = v;
        } else if (frame.size.w == 0u) {
            acc = max(acc, v);
        } else if (frame.size.w == 1u) {
            acc = min(acc, v);
        } else {
            acc = acc + v;
        }
        count = count + 1u;
    }
    var result = vec2<f32>(0.0, 0.0);
    if (count > 0u) {
        if (frame.size.w == 2u) {
            acc = acc / f32(count);
        }
        let centre = sample_point(id.x, id.y, f32(frame.size.z - 1u) * 0.5);
        result = vec2<f32>(acc, select(1.0, 2.0, clipped(centre)));
    }
    out_samples[id.y * frame.size.x + id.x] = result;
}
