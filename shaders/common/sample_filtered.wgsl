// Volume samples from the texture unit: hardware trilinear filtering of a
// normalised (8/16-bit) or float texture, clamped to the edge texels.
// Faster than eight loads everywhere; on lavapipe it computes in float and
// matches the CPU reference's exact interpolation.
//
// Bindings: @group(0) @binding(1) volume (texture_3d<f32>), @binding(5)
// volume_sampler (linear, clamp to edge). Returns texel units.

@group(0) @binding(1) var volume: texture_3d<f32>;
@group(0) @binding(5) var volume_sampler: sampler;

fn sample_texel(idx: vec3<f32>) -> f32 {
    let size = frame.space.volume_max.xyz + vec3<f32>(1.0);
    return textureSampleLevel(volume, volume_sampler, (idx + vec3<f32>(0.5)) / size, 0.0).x;
}

// Where `idx` lies among the surface field's blocks (2 voxels each).
fn surface_point(idx: vec3<f32>) -> vec3<f32> {
    return idx * 0.5 - vec3<f32>(0.25);
}
