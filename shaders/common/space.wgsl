// The volume's box and the half-spaces that clip it, in index space: one
// block at the end of every program's uniforms (`frame.space`, in Frame
// and in Reslice), mirrored by `SpaceUniforms` in src/render/uniforms.rs.
struct Space {
    // Largest voxel index per axis (w unused).
    volume_max: vec4<f32>,
    // x: clip half-spaces in use.
    counts: vec4<u32>,
    // Kept where dot(xyz, idx) + w >= 0; the first counts.x are used
    // (user planes and the crop box's six).
    clip: array<vec4<f32>, 16>,
}

// CLIPPING false: a pipeline for frames without clip planes or crop box.
override CLIPPING: bool = true;

// Within the box the voxels fill (half a voxel beyond the outer centres).
fn inside_volume(idx: vec3<f32>) -> bool {
    return all(idx >= vec3<f32>(-0.5)) && all(idx <= frame.space.volume_max.xyz + vec3<f32>(0.5));
}

// Whether a clip plane or the crop box cuts `idx` away.
fn clipped(idx: vec3<f32>) -> bool {
    if (!CLIPPING) {
        return false;
    }
    for (var i = 0u; i < frame.space.counts.x; i = i + 1u) {
        let h = frame.space.clip[i];
        if (dot(h.xyz, idx) + h.w < 0.0) {
            return true;
        }
    }
    return false;
}
