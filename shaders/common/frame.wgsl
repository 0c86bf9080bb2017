// Per-frame uniforms, shared by every pass.
//
// Keep in sync with `src/render/uniforms.rs` (FrameUniforms).
//
// Spaces: view space is right-handed, +x right, +y up, the camera looks
// along −z, in mm. Index space has voxel centres at integer coordinates.
// Pixels have their origin at the top-left corner, y down; a fragment's
// @builtin(position).xy is its pixel centre.
//
// Bindings: @group(0) @binding(0) frame.

struct Frame {
    // View-space point → continuous voxel index.
    index_from_view: mat4x4<f32>,
    // Index-space gradient → view-space gradient.
    normal_from_index: mat3x3<f32>,
    // The canvas the passes draw (`FramePlan::canvas`, the view and its
    // margins): width, height, 1 / width, 1 / height (pixels).
    canvas: vec4<f32>,
    // Half-extents of the view in x and y: mm (orthographic) or per mm of
    // depth (perspective); z is 1 for perspective.
    view_scale: vec4<f32>,
    // View depth of slice 0, slice spacing, slice count, opacity reference distance (mm).
    slices: vec4<f32>,
    // Footprint rectangle x0, y0, x1, y1 (pixels).
    footprint: vec4<f32>,
    // Stored → physical: slope, intercept; physical → table: first value, entries per unit.
    value_map: vec4<f32>,
    // Unit vector towards the light, view space.
    light: vec4<f32>,
    // Blinn–Phong: ambient, diffuse, specular, specular power.
    shading: vec4<f32>,
    // Linear RGBA behind the volume (straight alpha).
    background: vec4<f32>,
    // x: 1 when samples are lit by gradients (phong, raycast); y: 1 for
    // gradient-weighted specular; w: the colour table's last entry.
    mode: vec4<u32>,
    // Surface strengths where the specular weight starts and reaches 1
    // (`SPECULAR_RAMP`, src/shading/surface.rs).
    specular_ramp: vec4<f32>,
    // The part of the canvas shown: first pixel x, y; width, height.
    shown: vec4<u32>,
    // Gradient opacity: table entries per unit of |∇| (physical units per
    // mm), last entry, 1 when applied (the table follows the colour table
    // in `lut`).
    gradient_opacity: vec4<f32>,
    // The occlusion modes' light passes (`FramePlan::passes`), each: its
    // share of the light (0: no such pass), its mean light path per unit
    // of view depth, 1 when its slices are drawn back to front.
    passes: array<vec4<f32>, 2>,
    // The volume's box and clip half-spaces (common/space.wgsl).
    space: Space,
}

@group(0) @binding(0) var<uniform> frame: Frame;

// Pipeline-overridable constants: each kind of frame gets a pipeline that
// holds only the code it runs (`Variant`, src/render/pipelines.rs) —
// software rasterisers pay for code a frame never takes. The defaults are
// the general pipeline, which decides per frame from the uniforms.
// SHADING: 0 none, 1 Blinn–Phong, 2 Blinn–Phong with gradient-weighted
// specular, 3 gradient-weighted specular alone, 4 from frame.mode.
override SHADING: u32 = 4u;
// PERSPECTIVE: 0 orthographic, 1 perspective, 2 from frame.view_scale.z.
override PERSPECTIVE: u32 = 2u;
// GRADIENT_OPACITY: 0 none, 1 applied, 2 from frame.gradient_opacity.z.
override GRADIENT_OPACITY: u32 = 2u;

fn perspective() -> bool {
    if (PERSPECTIVE == 2u) {
        return frame.view_scale.z > 0.5;
    }
    return PERSPECTIVE == 1u;
}

// The view-space point seen through `pixel` on the plane at `depth` mm.
fn view_point(pixel: vec2<f32>, depth: f32) -> vec3<f32> {
    let ndc = vec2<f32>(pixel.x * frame.canvas.z * 2.0 - 1.0, 1.0 - pixel.y * frame.canvas.w * 2.0);
    let scale = select(1.0, depth, perspective());
    return vec3<f32>(ndc.x * frame.view_scale.x * scale, ndc.y * frame.view_scale.y * scale, -depth);
}

fn slice_depth(slice: u32) -> f32 {
    return frame.slices.x + f32(slice) * frame.slices.y;
}
