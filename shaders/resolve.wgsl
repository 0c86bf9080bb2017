// The accumulated premultiplied colour over the background, to straight
// alpha for an 8-bit target: the canvas's pixels `frame.shown`.
//
// Bindings: @group(0) @binding(0) frame, @binding(1) accum_texture (the
// colour target of the render passes), @binding(2) accum_buffer (the colour
// of the compute passes, row-major, a canvas per light pass: their colours
// add, the opacity is the first's). Inputs: vs_fullscreen. Mirrors
// `resolve` and `Accumulation::plus` in `src/reference/mod.rs`.

@group(0) @binding(1) var accum_texture: texture_2d<f32>;
@group(0) @binding(2) var<storage, read> accum_buffer: array<vec4<f32>>;

@fragment
fn fs_resolve(in: VertexOut) -> @location(0) vec4<f32> {
    return over_background(textureLoad(accum_texture, shown_pixel(in), 0));
}

@fragment
fn fs_resolve_buffer(in: VertexOut) -> @location(0) vec4<f32> {
    let p = vec2<u32>(shown_pixel(in));
    let i = p.y * u32(frame.canvas.x) + p.x;
    var c = accum_buffer[i];
    if (frame.passes[1].x > 0.0) {
        let pixels = u32(frame.canvas.x) * u32(frame.canvas.y);
        c = vec4<f32>(c.rgb + accum_buffer[i + pixels].rgb, c.a);
    }
    return over_background(c);
}

// The canvas pixel behind an output pixel.
fn shown_pixel(in: VertexOut) -> vec2<i32> {
    return vec2<i32>(floor(in.position.xy)) + vec2<i32>(frame.shown.xy);
}

fn over_background(c: vec4<f32>) -> vec4<f32> {
    let bg = frame.background;
    let out = c + vec4<f32>(bg.rgb * bg.a, bg.a) * (1.0 - c.a);
    var rgb = vec3<f32>(0.0);
    if (out.a > 0.0) {
        rgb = out.rgb / out.a;
    }
    return clamp(vec4<f32>(rgb, out.a), vec4<f32>(0.0), vec4<f32>(1.0));
}
