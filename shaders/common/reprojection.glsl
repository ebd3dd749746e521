// Finding a pixel's surface in the previous frame, for the temporal passes
// (ao_temporal.glsl, shadow_temporal.glsl). Needs `frame` (FrameData).
//
// The surface point is carried into the previous frame by the camera's
// motion (its world position from the view-space z, through the previous
// view and projection). The history texel nearest to where it lands is
// kept only where it saw the same surface: its point lies on this point's
// tangent plane (within 1% of the view distance), its normal agrees
// (cos > 0.9) and it saw the surface not too much coarser than this pixel
// does (a limit per pass). Disocclusions, camera cuts and objects that moved into or
// out of a pixel fail the test and start afresh.
//
// A history surface texel holds the oct-encoded world normal (xy), the
// view-space z (z) and the frames accumulated there (w; < 1 where nothing
// was).
#ifndef COMMON_REPROJECTION_GLSL
#define COMMON_REPROJECTION_GLSL

// Octahedral encoding of a unit vector into [-1, 1]^2.
vec2 oct_encode(vec3 n) {
    n /= abs(n.x) + abs(n.y) + abs(n.z);
    vec2 e = n.xy;
    if (n.z < 0.0) {
        e = (1.0 - abs(n.yx)) * vec2(n.x >= 0.0 ? 1.0 : -1.0, n.y >= 0.0 ? 1.0 : -1.0);
    }
    return e;
}

vec3 oct_decode(vec2 e) {
    vec3 n = vec3(e, 1.0 - abs(e.x) - abs(e.y));
    if (n.z < 0.0) {
        n.xy = (1.0 - abs(n.yx)) * vec2(n.x >= 0.0 ? 1.0 : -1.0, n.y >= 0.0 ? 1.0 : -1.0);
    }
    return normalize(n);
}

// View-space position at uv (0..1, top-left origin) and view-space z under
// projection P: inverts clip.xy = P (x, y, z, 1) (column-major P[col][row]),
// exact for perspective and orthographic matrices.
vec3 view_position_with(mat4 P, vec2 uv, float z) {
    float w = P[2][3] * z + P[3][3];
    vec2 ndc = uv * 2.0 - 1.0;
    float x = (ndc.x * w - P[2][0] * z - P[3][0]) / P[0][0];
    float y = (ndc.y * w - P[2][1] * z - P[3][1]) / P[1][1];
    return vec3(x, y, z);
}

// Height of a pixel's footprint at view-space z under projection P, up to
// a factor common to both frames (the image size): w / P[1][1].
float pixel_footprint(mat4 P, float z) {
    return abs((P[2][3] * z + P[3][3]) / P[1][1]);
}

// Where pixel `pixel` of an image `size` pixels, seeing world normal
// n_world at view-space z `z`, was in the previous frame: true, with the
// history's uv there and its frames accumulated, when the history surface
// texel nearest to it saw the same surface, at most `max_footprint_ratio`
// times coarser than this pixel (beyond it, after the camera moved much
// closer or cut to a closer view, the history is a blurred picture of the
// surface: worse than starting afresh for sharp signals). `motion` is the G-buffer's
// motion vector there (gbuffer.glsl; zero without one): where its mesh
// moved (w 2) the point's place then comes from it, elsewhere from the
// camera's motion alone, in full precision.
bool find_history(sampler2D history_surface, ivec2 pixel, uvec2 size, vec3 n_world, float z,
                  vec4 motion, float max_footprint_ratio, out vec2 uv, out float frames) {
    uv = vec2(0.0);
    frames = 0.0;
    vec2 uv_now = (vec2(pixel) + 0.5) / vec2(size);
    vec3 p_prev;
    if (motion.w > 1.5) {
        uv = uv_now + motion.xy;
        p_prev = view_position_with(frame.prev_proj, uv, motion.z);
    } else {
        vec3 p_view = view_position_with(frame.proj, uv_now, z);
        vec3 world = transpose(mat3(frame.view)) * (p_view - frame.view[3].xyz);
        p_prev = (frame.prev_view * vec4(world, 1.0)).xyz;
        vec4 clip = frame.prev_proj * vec4(p_prev, 1.0);
        if (clip.w <= 0.0) {
            return false;
        }
        uv = clip.xy / clip.w * 0.5 + 0.5;
    }
    // The nearest history texel's surface is tested (testing all four
    // cost as much as the AO itself on lavapipe).
    ivec2 q = ivec2(floor(uv * vec2(size)));
    if (any(lessThan(q, ivec2(0))) || any(greaterThanEqual(q, ivec2(size)))) {
        return false;
    }
    vec4 h = texelFetch(history_surface, q, 0);
    vec3 point = view_position_with(frame.prev_proj, (vec2(q) + 0.5) / vec2(size), h.z);
    vec3 n_prev = mat3(frame.prev_view) * n_world;
    bool same_plane = abs(dot(point - p_prev, n_prev)) <= 0.01 * abs(p_prev.z);
    bool same_normal = dot(oct_decode(h.xy), n_world) > 0.9;
    bool as_sharp = pixel_footprint(frame.prev_proj, p_prev.z)
        <= max_footprint_ratio * pixel_footprint(frame.proj, z);
    if (h.w >= 1.0 && same_plane && same_normal && as_sharp) {
        frames = h.w;
        return true;
    }
    return false;
}

// Layer `layer` of `history` at uv, filtered with the Catmull-Rom spline
// (sharper than bilinear: a history resampled every frame under motion
// blurs less) in five bilinear fetches: per axis the two middle weights
// merge into one fetch between their texels, and the four corner taps,
// whose weights are smallest, are left out (the rest renormalised).
vec4 catmull_rom_layer(sampler2DArray history, vec2 uv, float layer, vec2 size) {
    vec2 position = uv * size;
    vec2 centre1 = floor(position - 0.5) + 0.5;
    vec2 t = position - centre1;
    vec2 w0 = t * (-0.5 + t * (1.0 - 0.5 * t));
    vec2 w1 = 1.0 + t * t * (-2.5 + 1.5 * t);
    vec2 w2 = t * (0.5 + t * (2.0 - 1.5 * t));
    vec2 w3 = t * t * (-0.5 + 0.5 * t);
    vec2 w12 = w1 + w2;
    vec2 uv0 = (centre1 - 1.0) / size;
    vec2 uv12 = (centre1 + w2 / w12) / size;
    vec2 uv3 = (centre1 + 2.0) / size;
    vec4 sum = textureLod(history, vec3(uv12.x, uv0.y, layer), 0.0) * (w12.x * w0.y)
             + textureLod(history, vec3(uv0.x, uv12.y, layer), 0.0) * (w0.x * w12.y)
             + textureLod(history, vec3(uv12, layer), 0.0) * (w12.x * w12.y)
             + textureLod(history, vec3(uv3.x, uv12.y, layer), 0.0) * (w3.x * w12.y)
             + textureLod(history, vec3(uv12.x, uv3.y, layer), 0.0) * (w12.x * w3.y);
    float weight = w12.x * w0.y + w0.x * w12.y + w12.x * w12.y + w3.x * w12.y + w12.x * w3.y;
    return sum / weight;
}

// The history surface texel of this frame's pixel: world normal n_world,
// view-space z `z`, `frames` accumulated.
vec4 history_surface_texel(vec3 n_world, float z, float frames) {
    return vec4(oct_encode(n_world), z, frames);
}

#endif
