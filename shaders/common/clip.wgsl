// Whether a clip plane or the crop box cuts `idx` (index space) away:
// `frame.clip` holds half-spaces kept where dot(n, idx) + d >= 0, and
// CLIP_COUNT (the program's own uniform field) says how many are set.
// CLIPPING false: a pipeline for frames without clip planes or crop box.
override CLIPPING: bool = true;

fn clipped(idx: vec3<f32>) -> bool {
    if (!CLIPPING) {
        return false;
    }
    for (var i = 0u; i < CLIP_COUNT; i = i + 1u) {
        let h = frame.clip[i];
        if (dot(h.xyz, idx) + h.w < 0.0) {
            return true;
        }
    }
    return false;
}
