// Volume sampling, classification and lighting: everything about one
// sample on one slice.
//
// Mirrors `src/reference/sampler.rs` function by function (names match).
// Needs `sample_texel` (sample_filtered.wgsl or sample_exact.wgsl).
// Bindings: @group(0) @binding(2) lut (RGBA, linear RGB and opacity per
// reference distance; then the gradient-opacity table, factors in x); @binding(6) surface (R8Unorm, one texel per 2×2×2
// voxels: `SurfaceField`), @binding(7) occupancy (R8Uint, one texel per
// brick of OCCUPANCY_CELLS³ cells: 0 where no sample can show under the
// transfer function, src/render/occupancy.rs).

@group(0) @binding(2) var<storage, read> lut: array<vec4<f32>>;
@group(0) @binding(6) var surface: texture_3d<f32>;
@group(0) @binding(7) var occupancy: texture_3d<u32>;

// Keep in sync with `render::occupancy::CELLS`.
const OCCUPANCY_CELLS: u32 = 8u;

// Whether the sample at `idx` can show: the brick of the cell it
// interpolates in (clamped as the sample is; the texture's last brick for
// any beyond it, as for the one texel that shows everywhere) is not
// transparent. Exact: a sample in a transparent brick has opacity 0.
fn may_show(idx: vec3<f32>) -> bool {
    let p = clamp(idx, vec3<f32>(0.0), frame.space.volume_max.xyz);
    let brick = min(vec3<u32>(p) / OCCUPANCY_CELLS, textureDimensions(occupancy) - vec3<u32>(1u));
    return textureLoad(occupancy, brick, 0).x != 0u;
}

fn index_point(view: vec3<f32>) -> vec3<f32> {
    return (frame.index_from_view * vec4<f32>(view, 1.0)).xyz;
}

// Texel units → physical units (the slope includes the texel format's scale).
fn physical_value(idx: vec3<f32>) -> f32 {
    return sample_texel(idx) * frame.value_map.x + frame.value_map.y;
}

// Linear RGB and reference opacity, interpolated between table entries.
fn classify(value: f32) -> vec4<f32> {
    let p = table_position((value - frame.value_map.z) * frame.value_map.w, f32(frame.mode.w));
    return mix(lut[p.i0], lut[p.i1], p.f);
}

// Where `u` falls in a table whose last entry is `last`, clamped to it:
// the entries either side and the second's share (`table_position`,
// src/transfer/mod.rs).
struct TablePosition {
    i0: u32,
    i1: u32,
    f: f32,
}

fn table_position(u: f32, last: f32) -> TablePosition {
    let v = clamp(u, 0.0, last);
    let i0 = floor(v);
    return TablePosition(u32(i0), u32(min(i0 + 1.0, last)), v - i0);
}

fn gradient_opacity_applies() -> bool {
    if (GRADIENT_OPACITY == 2u) {
        return frame.gradient_opacity.z > 0.5;
    }
    return GRADIENT_OPACITY == 1u;
}

// The gradient-opacity factor at |∇| = `g`, linear between table entries
// (`GradientTable::factor`, src/transfer/mod.rs).
fn gradient_factor(g: f32) -> f32 {
    let p = table_position(g * frame.gradient_opacity.x, frame.gradient_opacity.y);
    let first = frame.mode.w + 1u;
    let a = lut[first + p.i0].x;
    let b = lut[first + p.i1].x;
    return a + (b - a) * p.f;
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

// What a sample adds to the opacity buffer: its optical depth −ln(1 − α),
// opaque samples ln 255 per reference distance (`optical_depth`,
// src/shading/mod.rs).
fn optical_depth(alpha: f32) -> f32 {
    if (alpha <= 0.0) {
        return 0.0;
    }
    return min(-log(max(1.0 - alpha, 1e-30)), 5.541264 * frame.slices.y / frame.slices.w);
}

// The distance between slices along this pixel's ray.
fn step_length(pixel: vec2<f32>) -> f32 {
    if (perspective()) {
        let v = view_point(pixel, 1.0);
        return frame.slices.y * length(v) / abs(v.z);
    }
    return frame.slices.y;
}

// Central differences of physical values over ±1 voxel, in view space
// (physical units per mm).
fn gradient_in_view(idx: vec3<f32>) -> vec3<f32> {
    let reach = 1.0;
    let g = vec3<f32>(
        physical_value(idx + vec3<f32>(reach, 0.0, 0.0)) - physical_value(idx - vec3<f32>(reach, 0.0, 0.0)),
        physical_value(idx + vec3<f32>(0.0, reach, 0.0)) - physical_value(idx - vec3<f32>(0.0, reach, 0.0)),
        physical_value(idx + vec3<f32>(0.0, 0.0, reach)) - physical_value(idx - vec3<f32>(0.0, 0.0, reach)),
    ) * (0.5 / reach);
    return frame.normal_from_index * g;
}

fn to_eye(view: vec3<f32>) -> vec3<f32> {
    if (perspective()) {
        return -normalize(view);
    }
    return vec3<f32>(0.0, 0.0, 1.0);
}

// Two-sided normal from a gradient, facing the eye.
fn facing_normal(g: vec3<f32>, eye: vec3<f32>) -> vec3<f32> {
    var normal = eye;
    if (length(g) > 1e-6) {
        normal = -normalize(g);
    }
    if (dot(normal, eye) < 0.0) {
        normal = -normal;
    }
    return normal;
}

fn load_surface(p: vec3<u32>) -> f32 {
    return textureLoad(surface, p, 0).x;
}

// `SurfaceField::sample`: trilinear between block centres (voxel 2b + 0.5),
// clamped at the edges; loads, so it needs no sampler for any volume format.
fn surface_strength(idx: vec3<f32>) -> f32 {
    let max_block = vec3<f32>(textureDimensions(surface) - vec3<u32>(1u));
    let p = clamp(surface_point(idx), vec3<f32>(0.0), max_block);
    let i0 = floor(p);
    let f = p - i0;
    let a = vec3<u32>(i0);
    let b = vec3<u32>(min(i0 + vec3<f32>(1.0), max_block));
    let c00 = mix(load_surface(vec3<u32>(a.x, a.y, a.z)), load_surface(vec3<u32>(b.x, a.y, a.z)), f.x);
    let c10 = mix(load_surface(vec3<u32>(a.x, b.y, a.z)), load_surface(vec3<u32>(b.x, b.y, a.z)), f.x);
    let c01 = mix(load_surface(vec3<u32>(a.x, a.y, b.z)), load_surface(vec3<u32>(b.x, a.y, b.z)), f.x);
    let c11 = mix(load_surface(vec3<u32>(a.x, b.y, b.z)), load_surface(vec3<u32>(b.x, b.y, b.z)), f.x);
    return mix(mix(c00, c10, f.y), mix(c01, c11, f.y), f.z);
}

// 0 for homogeneous or speckled regions, 1 on surfaces: a smoothstep of the
// surface field (block-averaged gradient magnitude, which averages speckle out).
fn specular_weight(idx: vec3<f32>) -> f32 {
    return smoothstep(frame.specular_ramp.x, frame.specular_ramp.y, surface_strength(idx));
}

fn specular_term(normal: vec3<f32>, eye: vec3<f32>) -> f32 {
    let half_vector = normalize(frame.light.xyz + eye);
    return frame.shading.z * pow(max(dot(normal, half_vector), 0.0), frame.shading.w);
}

// Two-sided Blinn–Phong with the frame's light; with gradient specular on,
// the specular term is weighted by the gradient magnitude.
fn blinn_phong(colour: vec3<f32>, idx: vec3<f32>, gradient: vec3<f32>, view: vec3<f32>) -> vec3<f32> {
    let eye = to_eye(view);
    let normal = facing_normal(gradient, eye);
    let diffuse = max(dot(normal, frame.light.xyz), 0.0);
    var specular = specular_term(normal, eye);
    if (SHADING == 2u || (SHADING == 4u && frame.mode.y == 1u)) {
        specular = specular * specular_weight(idx);
    }
    return colour * (frame.shading.x + frame.shading.y * diffuse) + vec3<f32>(specular);
}

// Gradient-weighted specular alone (mdos, dos, slicing): surfaces shine,
// homogeneous and speckled regions stay matte. `gradient` is the sample's
// where `known`; else it is taken here, only where the weight needs it.
fn gradient_specular(idx: vec3<f32>, view: vec3<f32>, known: bool, gradient: vec3<f32>) -> f32 {
    let eye = to_eye(view);
    let weight = specular_weight(idx);
    if (weight <= 0.0) {
        return 0.0;
    }
    var g = gradient;
    if (!known) {
        g = gradient_in_view(idx);
    }
    return specular_term(facing_normal(g, eye), eye) * weight;
}

// Where the sample seen through `pixel` on slice `slice` lies, in index space.
fn slice_index(pixel: vec2<f32>, slice: u32) -> vec3<f32> {
    return index_point(view_point(pixel, slice_depth(slice)));
}

// Colour (before occlusion) and corrected opacity of the sample seen
// through `pixel` on slice `slice`; zero opacity outside the volume.
fn slice_sample(pixel: vec2<f32>, slice: u32) -> vec4<f32> {
    let view = view_point(pixel, slice_depth(slice));
    let idx = index_point(view);
    if (!inside_volume(idx) || clipped(idx)) {
        return vec4<f32>(0.0);
    }
    let c = classify(physical_value(idx));
    var reference = c.a;
    // The gradient, once: gradient opacity and the shading may both need it.
    var gradient = vec3<f32>(0.0);
    if (gradient_opacity_applies()) {
        gradient = gradient_in_view(idx);
        reference = reference * gradient_factor(length(gradient));
    }
    let alpha = correct_opacity(reference, step_length(pixel));
    var colour = c.rgb;
    if (alpha > 0.0) {
        if (SHADING == 1u || SHADING == 2u || (SHADING == 4u && frame.mode.x == 1u)) {
            if (!gradient_opacity_applies()) {
                gradient = gradient_in_view(idx);
            }
            colour = blinn_phong(c.rgb, idx, gradient, view);
        } else if (SHADING == 3u || (SHADING == 4u && frame.mode.y == 1u)) {
            colour = c.rgb + vec3<f32>(gradient_specular(idx, view, gradient_opacity_applies(), gradient));
        }
    }
    return vec4<f32>(colour, alpha);
}

// Front-to-back compositing of a premultiplied sample.
fn under(dst: vec4<f32>, src: vec4<f32>) -> vec4<f32> {
    return dst + src * (1.0 - dst.a);
}

// Back-to-front compositing of a premultiplied sample.
fn over(dst: vec4<f32>, src: vec4<f32>) -> vec4<f32> {
    return src + dst * (1.0 - src.a);
}
