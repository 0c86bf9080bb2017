// Vertex stages: a quad over the volume's footprint (one instance per
// slice), or a triangle over the whole target.
//
// Inputs: frame.footprint, frame.canvas. Output: clip position, and the
// slice index as a flat varying.

struct VertexOut {
    @builtin(position) position: vec4<f32>,
    @location(0) @interpolate(flat) slice: u32,
}

fn pixel_to_clip(pixel: vec2<f32>) -> vec4<f32> {
    return vec4<f32>(pixel.x * frame.canvas.z * 2.0 - 1.0, 1.0 - pixel.y * frame.canvas.w * 2.0, 0.0, 1.0);
}

@vertex
fn vs_footprint(@builtin(vertex_index) vertex: u32, @builtin(instance_index) instance: u32) -> VertexOut {
    var corners = array<vec2<f32>, 6>(
        vec2<f32>(0.0, 0.0), vec2<f32>(1.0, 0.0), vec2<f32>(0.0, 1.0),
        vec2<f32>(0.0, 1.0), vec2<f32>(1.0, 0.0), vec2<f32>(1.0, 1.0),
    );
    let pixel = mix(frame.footprint.xy, frame.footprint.zw, corners[vertex]);
    return VertexOut(pixel_to_clip(pixel), instance);
}

@vertex
fn vs_fullscreen(@builtin(vertex_index) vertex: u32) -> VertexOut {
    let uv = vec2<f32>(f32((vertex << 1u) & 2u), f32(vertex & 2u));
    return VertexOut(vec4<f32>(uv * vec2<f32>(2.0, -2.0) + vec2<f32>(-1.0, 1.0), 0.0, 1.0), 0u);
}
