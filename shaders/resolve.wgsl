// The accumulated premultiplied colour over the background, to straight
// alpha for an 8-bit target.
//
// Bindings: @group(0) @binding(0) frame, @binding(1) accum (the colour
// buffer). Inputs: vs_fullscreen. Mirrors `resolve` in `src/reference/mod.rs`.

@group(0) @binding(1) var accum: texture_2d<f32>;

@fragment
fn fs_resolve(in: VertexOut) -> @location(0) vec4<f32> {
    let c = textureLoad(accum, vec2<i32>(floor(in.position.xy)), 0);
    let bg = frame.background;
    let out = c + vec4<f32>(bg.rgb * bg.a, bg.a) * (1.0 - c.a);
    var rgb = vec3<f32>(0.0);
    if (out.a > 0.0) {
        rgb = out.rgb / out.a;
    }
    return clamp(vec4<f32>(rgb, out.a), vec4<f32>(0.0), vec4<f32>(1.0));
}
