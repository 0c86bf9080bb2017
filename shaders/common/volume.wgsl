// Volume sampling, classification and lighting: everything about one
// sample on one slice.
//
// Mirrors `src/reference/sampler.rs` function by function (names match).
// Needs `sample_texel` (sample_filtered.wgsl or sample_exact.wgsl).
// Bindings: @group(0) @binding(2) lut (RGBA, linear RGB and opacity per
// reference distance).

@group(0) @binding(2) var<storage, read> lut: array<vec4<f32>>;

fn index_point(view: vec3<f32>) -> vec3<f32> {
    return (frame.index_from_view * vec4<f32>(view, 1.0)).xyz;
}

// Within the box the voxels fill (half a voxel beyond the outer centres).
fn inside_volume(idx: vec3<f32>) -> bool {
    return all(idx >= vec3<f32>(-0.5)) && all(idx <= frame.volume_max.xyz + vec3<f32>(0.5));
}

// Texel units → physical units (the slope includes the texel format's scale).
fn physical_value(idx: vec3<f32>) -> f32 {
    return sample_texel(idx) * frame.value_map.x + frame.value_map.y;
}

// Linear RGB and reference opacity, interpolated between table entries.
fn classify(value: f32) -> vec4<f32> {
    let last = frame.volume_max.w;
    let u = clamp((value - frame.value_map.z) * frame.value_map.w, 0.0, last);
    let i0 = floor(u);
    let i1 = min(i0 + 1.0, last);
    return mix(lut[u32(i0)], lut[u32(i1)], u - i0);
}

// α = 1 − (1 − α_ref)^(step / reference).
fn correct_opacity(alpha_ref: f32, step: f32) -> f32 {
    if (alpha_ref >= 1.0) {
        return 1.0;
    }
    if (alpha_ref <= 0.0) {
        return 0.0;
    }
    return 1.0 - pow(1.0 - alpha_ref, step / frame.slices.w);
}

// The distance between slices along this pixel's ray.
fn step_length(pixel: vec2<f32>) -> f32 {
    if (frame.view_scale.z > 0.5) {
        let v = view_point(pixel, 1.0);
        return frame.slices.y * length(v) / abs(v.z);
    }
    return frame.slices.y;
}

// Central differences of physical values, in view space.
fn gradient_in_view(idx: vec3<f32>) -> vec3<f32> {
    let g = vec3<f32>(
        physical_value(idx + vec3<f32>(1.0, 0.0, 0.0)) - physical_value(idx - vec3<f32>(1.0, 0.0, 0.0)),
        physical_value(idx + vec3<f32>(0.0, 1.0, 0.0)) - physical_value(idx - vec3<f32>(0.0, 1.0, 0.0)),
        physical_value(idx + vec3<f32>(0.0, 0.0, 1.0)) - physical_value(idx - vec3<f32>(0.0, 0.0, 1.0)),
    ) * 0.5;
    return frame.normal_from_index * g;
}

// Two-sided Blinn–Phong with the frame's light.
fn blinn_phong(colour: vec3<f32>, idx: vec3<f32>, view: vec3<f32>) -> vec3<f32> {
    var to_eye = vec3<f32>(0.0, 0.0, 1.0);
    if (frame.view_scale.z > 0.5) {
        to_eye = -normalize(view);
    }
    let g = gradient_in_view(idx);
    var normal = to_eye;
    if (length(g) > 1e-6) {
        normal = -normalize(g);
    }
    if (dot(normal, to_eye) < 0.0) {
        normal = -normal;
    }
    let light = frame.light.xyz;
    let diffuse = max(dot(normal, light), 0.0);
    let half_vector = normalize(light + to_eye);
    let specular = pow(max(dot(normal, half_vector), 0.0), frame.shading.w);
    return colour * (frame.shading.x + frame.shading.y * diffuse) + vec3<f32>(frame.shading.z * specular);
}

// Colour (before occlusion) and corrected opacity of the sample seen
// through `pixel` on slice `slice`; zero opacity outside the volume.
fn slice_sample(pixel: vec2<f32>, slice: u32) -> vec4<f32> {
    let view = view_point(pixel, slice_depth(slice));
    let idx = index_point(view);
    if (!inside_volume(idx)) {
        return vec4<f32>(0.0);
    }
    let c = classify(physical_value(idx));
    let alpha = correct_opacity(c.a, step_length(pixel));
    var colour = c.rgb;
    if (frame.mode.x == 1u && alpha > 0.0) {
        colour = blinn_phong(c.rgb, idx, view);
    }
    return vec4<f32>(colour, alpha);
}

// Front-to-back compositing of a premultiplied sample.
fn under(dst: vec4<f32>, src: vec4<f32>) -> vec4<f32> {
    return dst + src * (1.0 - dst.a);
}
