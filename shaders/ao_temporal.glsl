// Temporal accumulation of the ambient visibility (crates/passes/src/ao/temporal.rs).
//
// Each pixel finds its surface in the previous frame's history
// (find_history, common/reprojection.glsl); disocclusions, camera cuts and
// objects that moved into or out of a pixel fail its test and start afresh. The history is then clamped to this
// frame's neighbourhood (seven pixels of its 3x3 block: mean +-
// AO_CLAMP_SIGMA standard deviations), which bounds how long a change that
// the test cannot see (an occluder moving beside a static surface) lingers.
// Each frame after a history's first adds the mean of that neighbourhood
// rather than the pixel alone: seven times the samples for two fetches. The result is the running mean of the last
// frames, up to pc.samples of them: weight 1 / n for the n-th.
//
// Bindings: 3 this frame's value, 4 the history value, 5 the history
// surface (oct-encoded world normal in xy, view-space z in z, frames
// accumulated in w), 6 the new value, 7 the new history surface; with
// HAS_IRRADIANCE (SSDO) 8 this frame's irradiance, 9 the history's, 10 the
// new one: kept and rejected with the value, clamped to the box of the
// pixel's and its four edge neighbours' irradiance.
// Binding 2: the G-buffer's motion vectors (full resolution).
// pc.aux bit 0: the history is valid (else every pixel starts afresh), bit
// 1: binding 2 holds motion vectors;
// pc.samples: most frames averaged; pc.aux_f: samples per pixel per frame.
#version 460
#include "ao_common.glsl"
#include "common/reprojection.glsl"

layout(local_size_x = 8, local_size_y = 8) in;
layout(set = 0, binding = 2) uniform sampler2D motion_vectors;
layout(set = 0, binding = 3) uniform sampler2D current_ao;
layout(set = 0, binding = 4) uniform sampler2D history_ao;
layout(set = 0, binding = 5) uniform sampler2D history_surface;
layout(set = 0, binding = 6, AO_VALUE_FORMAT) uniform writeonly image2D out_ao;
layout(set = 0, binding = 7, rgba16f) uniform writeonly image2D out_surface;
#ifdef HAS_IRRADIANCE
layout(set = 0, binding = 8) uniform sampler2D current_irradiance;
layout(set = 0, binding = 9) uniform sampler2D history_irradiance;
layout(set = 0, binding = 10, rgba16f) uniform writeonly image2D out_irradiance;
#endif

const uint TEMPORAL_HISTORY_VALID = 1u;
const uint TEMPORAL_HAS_MOTION = 2u;
// Occlusion is smooth: a history seen coarser still beats starting afresh
// (bench's camera cut: 0.0134 against 0.0193 with it, 0.0192 limited to
// 1.5x), up to this ratio.
const float AO_MAX_FOOTPRINT_RATIO = 8.0;
const float AO_CLAMP_SIGMA = 1.0;

#if AO_BENT_NORMAL
float current_visibility(vec4 v) { return v.r; }
#else
float current_visibility(float v) { return v; }
#endif

void main() {
    ivec2 pixel = ivec2(gl_GlobalInvocationID.xy);
    if (any(greaterThanEqual(uvec2(pixel), pc.size))) {
        return;
    }
    vec4 surface = texelFetch(work_surface, pixel, 0);
    if (!ao_is_surface(surface)) {
        imageStore(out_ao, pixel, AO_BACKGROUND);
        imageStore(out_surface, pixel, vec4(0.0));
#ifdef HAS_IRRADIANCE
        imageStore(out_irradiance, pixel, AO_BACKGROUND_IRRADIANCE);
#endif
        return;
    }
    AO_VALUE current = AO_VALUE_OF(texelFetch(current_ao, pixel, 0));
    ivec2 last = ivec2(pc.size) - 1;

    // This frame's neighbourhood: two gathers of the visibility, the 2x2
    // blocks above-left and below-right of the pixel, seven texels of its
    // 3x3 block (the pixel itself in both) for two fetches.
    vec2 inv_size = 1.0 / vec2(pc.size);
    vec4 above = textureGather(current_ao, vec2(pixel) * inv_size, 0);
    vec4 below = textureGather(current_ao, vec2(pixel + 1) * inv_size, 0);
    float m1 = dot(above, vec4(1.0)) + below.x + below.y + below.z;
    float m2 = dot(above, above) + dot(below.xyz, below.xyz);
    float mean = m1 / 7.0;
    float sigma = sqrt(max(m2 / 7.0 - mean * mean, 0.0));
#if AO_BENT_NORMAL
    AO_VALUE neighbourhood = vec4(mean, current.gba);
#else
    AO_VALUE neighbourhood = mean;
#endif

    vec3 n_world = surface.xyz;
    AO_VALUE history = current;
    float frames = 0.0;
#ifdef HAS_IRRADIANCE
    vec3 irradiance_now = texelFetch(current_irradiance, pixel, 0).rgb;
    vec3 irradiance_before = irradiance_now;
#endif
    vec2 uv;
    // The full-resolution motion vector at this pixel's centre.
    // (Read only when a mesh moved: elsewhere the camera's motion is exact.)
    vec4 motion = (pc.aux & TEMPORAL_HAS_MOTION) != 0u && frame.counts.w > 0u
        ? textureLod(motion_vectors, (vec2(pixel) + 0.5) / vec2(pc.size), 0.0)
        : vec4(0.0);
    if ((pc.aux & TEMPORAL_HISTORY_VALID) != 0u
        && find_history(history_surface, pixel, pc.size, n_world, surface.w, motion,
                        AO_MAX_FOOTPRINT_RATIO, uv, frames)) {
        // Filtered between the four texels around the point (one filtered
        // fetch; a neighbour on another surface is bounded by the clamp
        // below).
        history = AO_VALUE_OF(textureLod(history_ao, uv, 0.0));
#ifdef HAS_IRRADIANCE
        irradiance_before = textureLod(history_irradiance, uv, 0.0).rgb;
#endif
    }
    // Clamp the history's visibility to what this frame's neighbourhood
    // allows. The spread of a few samples can be 0 by chance (all five
    // pixels open where the truth is 0.9), so it is at least the standard
    // error of the neighbourhood's mean for a visibility of the history's:
    // sqrt(h (1 - h) / (7 samples)), pc.aux_f samples per pixel.
    float h = current_visibility(history);
    sigma = max(sigma, sqrt(max(h * (1.0 - h), 0.0) / (7.0 * pc.aux_f)));
    float lo = mean - AO_CLAMP_SIGMA * sigma, hi = mean + AO_CLAMP_SIGMA * sigma;
#if AO_BENT_NORMAL
    history.r = clamp(history.r, lo, hi);
#else
    history = clamp(history, lo, hi);
#endif
    float n = min(frames + 1.0, float(pc.samples));
    // With a history, this frame adds its neighbourhood's mean: seven
    // pixels' samples for one pixel's cost, a small spatial filter whose
    // blur across edges the history's own samples outweigh. A history's
    // first frame is the pixel's own estimate.
    AO_VALUE added = frames > 0.0 ? neighbourhood : current;
    AO_VALUE result = mix(history, added, 1.0 / n);
#if AO_BENT_NORMAL
    imageStore(out_ao, pixel, result);
#else
    imageStore(out_ao, pixel, vec4(result));
#endif
    imageStore(out_surface, pixel, history_surface_texel(n_world, surface.w, n));
#ifdef HAS_IRRADIANCE
    vec3 lo_e = irradiance_now, hi_e = irradiance_now;
    for (int k = 0; k < 4; ++k) {
        ivec2 q = clamp(pixel + ivec2(k == 0 ? 1 : k == 1 ? -1 : 0, k == 2 ? 1 : k == 3 ? -1 : 0), ivec2(0), last);
        vec3 e = texelFetch(current_irradiance, q, 0).rgb;
        lo_e = min(lo_e, e);
        hi_e = max(hi_e, e);
    }
    irradiance_before = clamp(irradiance_before, lo_e, hi_e);
    imageStore(out_irradiance, pixel, vec4(mix(irradiance_before, irradiance_now, 1.0 / n), 1.0));
#endif
}
