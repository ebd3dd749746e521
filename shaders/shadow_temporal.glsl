// Temporal accumulation of each light's visibility (crates/passes/src/shadow/temporal.rs).
//
// The resolve's rotated filter patterns move every frame (frame.counts.z);
// here each pixel finds its surface in the previous frame's history
// (find_history, common/reprojection.glsl), clamps the history to the box
// of this frame's 3x3 neighbourhood (mean +- one standard deviation,
// within its range, and always holding the pixel's own value), light by light, and blends this
// frame's mask into it: the running mean of up to pc.max_frames frames,
// weight 1 / n for the n-th, more where the box had to move the history
// (a shadow moving in or out: the history is stale there) and where the
// history holds a sharp edge read between texel centres (resampling it
// would blur the edge; only penumbrae have noise to average). Where the test fails (disocclusion, a cut, an
// object that moved into the pixel) the pixel starts afresh from this
// frame's mask. The box bounds what the test cannot see: a shadow moving
// over a static surface leaves the history where the neighbourhood no
// longer holds its value.
//
// One invocation per pixel and mask layer (four lights); layer 0 writes the
// history surface. Bindings: 1 the G-buffer normal (world normal, view-space
// z; z >= 0 where no surface is), 2 this frame's mask, 3 the history mask
// (filtered), 4 the history surface, 5 the new history (RGBA16F, so that
// small weights still move it), 6 the new history surface, 7 the mask the
// lighting reads (RGBA8), 8 the G-buffer's motion vectors.
#version 460
#include "common/frame.glsl"

layout(local_size_x = 8, local_size_y = 8) in;
layout(set = 0, binding = 0) uniform Frame { FrameData frame; };
layout(set = 0, binding = 1) uniform sampler2D gbuffer_normal;
layout(set = 0, binding = 2) uniform sampler2DArray current_mask;
layout(set = 0, binding = 3) uniform sampler2DArray history_mask;
layout(set = 0, binding = 4) uniform sampler2D history_surface;
layout(set = 0, binding = 5, rgba16f) uniform writeonly image2DArray out_history;
layout(set = 0, binding = 6, rgba16f) uniform writeonly image2D out_surface;
layout(set = 0, binding = 7, rgba8) uniform writeonly image2DArray out_mask;
layout(set = 0, binding = 8) uniform sampler2D motion_vectors;

layout(push_constant) uniform Push {
    uvec2 size;
    uint layers;
    uint flags;      // bit 0: the history is valid; bit 1: binding 8 holds motion vectors
    uint max_frames;
} pc;

#include "common/reprojection.glsl"

const uint HISTORY_VALID = 1u;
const uint HAS_MOTION = 2u;
// Shadow edges are sharp: a history seen 1.5x coarser than the pixel is
// dropped (bench's camera cut doubled the error, 0.0393 against 0.0196
// afresh, without the limit).
const float MAX_FOOTPRINT_RATIO = 1.5;
// This frame's weight per unit the box moved the history.
const float STALE_RESPONSE = 4.0;
// Width of the clamp in standard deviations of the neighbourhood.
const float CLAMP_SIGMA = 1.0;
// Spreads of the history around the point between which this frame's
// weight rises from 1/n to 1.
const vec2 SHARP_SPREAD = vec2(0.1, 0.4);
// Texels off a texel centre from which a read counts as resampling.
const float CENTRE_TOLERANCE = 0.1;

void main() {
    ivec3 id = ivec3(gl_GlobalInvocationID);
    if (any(greaterThanEqual(uvec2(id.xy), pc.size)) || uint(id.z) >= pc.layers) {
        return;
    }
    ivec2 pixel = id.xy;
    bool first_layer = id.z == 0;
    vec4 current = texelFetch(current_mask, id, 0);
    vec4 surface = texelFetch(gbuffer_normal, pixel, 0);
    if (surface.w >= 0.0) {
        imageStore(out_history, id, current);
        imageStore(out_mask, id, current);
        if (first_layer) {
            imageStore(out_surface, pixel, vec4(0.0));
        }
        return;
    }
    vec2 uv;
    float frames = 0.0;
    vec4 history = current;
    // How far the box moved each light's history: a stale history (a
    // shadow moved in or out) gives way to this frame in proportion.
    vec4 moved = vec4(0.0);
    // How sharp the history is where it is read (see below).
    vec4 spread = vec4(0.0);
    // (Read only when a mesh moved: elsewhere the camera's motion is exact.)
    vec4 motion = (pc.flags & HAS_MOTION) != 0u && frame.counts.w > 0u
        ? texelFetch(motion_vectors, pixel, 0)
        : vec4(0.0);
    if ((pc.flags & HISTORY_VALID) != 0u
        && find_history(history_surface, pixel, pc.size, surface.xyz, surface.w, motion,
                        MAX_FOOTPRINT_RATIO, uv, frames)) {
        // Filtered around the point (Catmull-Rom, so that resampling every
        // frame does not blur edges); a neighbour on another surface, and
        // the spline's overshoot, are bounded by the box below.
        history = catmull_rom_layer(history_mask, uv, float(id.z), vec2(pc.size));
        // This frame's 3x3 neighbourhood, per light: its mean +-
        // CLAMP_SIGMA standard deviations, within its range.
        ivec2 last = ivec2(pc.size) - 1;
        vec4 lo = current, hi = current, m1 = vec4(0.0), m2 = vec4(0.0);
        for (int dy = -1; dy <= 1; ++dy) {
            for (int dx = -1; dx <= 1; ++dx) {
                ivec2 q = clamp(pixel + ivec2(dx, dy), ivec2(0), last);
                vec4 v = texelFetch(current_mask, ivec3(q, id.z), 0);
                lo = min(lo, v);
                hi = max(hi, v);
                m1 += v;
                m2 += v * v;
            }
        }
        vec4 mean = m1 / 9.0;
        vec4 sigma = sqrt(max(m2 / 9.0 - mean * mean, 0.0));
        // The pixel's own value always lies inside: a history equal to it
        // stays (a static picture is left as it is).
        lo = min(max(lo, mean - CLAMP_SIGMA * sigma), current);
        hi = max(min(hi, mean + CLAMP_SIGMA * sigma), current);
        vec4 clamped = clamp(history, lo, hi);
        // The history's own spread over the four texels around the point:
        // where it holds a sharp edge, any resampling puts a blurred value
        // between them, and blending it in every frame moves the edge off
        // the truth (measured on bench at 640x360: PCSS 0.0065 against the
        // plain 0.0039 after 8 frames of orbit). Sharp edges carry no noise
        // to average away; noisy penumbrae have a smooth history.
        ivec2 corner = ivec2(floor(uv * vec2(pc.size) - 0.5));
        vec4 t00 = texelFetch(history_mask, ivec3(clamp(corner, ivec2(0), last), id.z), 0);
        vec4 t10 = texelFetch(history_mask, ivec3(clamp(corner + ivec2(1, 0), ivec2(0), last), id.z), 0);
        vec4 t01 = texelFetch(history_mask, ivec3(clamp(corner + ivec2(0, 1), ivec2(0), last), id.z), 0);
        vec4 t11 = texelFetch(history_mask, ivec3(clamp(corner + ivec2(1, 1), ivec2(0), last), id.z), 0);
        spread = max(max(t00, t10), max(t01, t11)) - min(min(t00, t10), min(t01, t11));
        // Only a read between texel centres blurs: at a centre the filter
        // returns the texel itself (a still camera), and a history read
        // there keeps accumulating even where it is still noisy (few
        // traced rays, whose first frames look as sharp as an edge).
        // Fully from a tenth of a texel off: moving views keep the edge
        // protection they had.
        vec2 f = fract(uv * vec2(pc.size) - 0.5);
        vec2 off = min(f, 1.0 - f);
        spread *= clamp(max(off.x, off.y) / CENTRE_TOLERANCE, 0.0, 1.0);
        moved = abs(history - clamped);
        history = clamped;
    }
    float n = min(frames + 1.0, float(pc.max_frames));
    vec4 weight = max(vec4(1.0 / n), min(STALE_RESPONSE * moved, 1.0));
    // A sharp history gives way to this frame: fully from a spread of
    // SHARP_SPREAD.y, not at all below SHARP_SPREAD.x.
    weight = max(weight, clamp((spread - SHARP_SPREAD.x) / (SHARP_SPREAD.y - SHARP_SPREAD.x), 0.0, 1.0));
    vec4 result = mix(history, current, weight);
    imageStore(out_history, id, result);
    imageStore(out_mask, id, result);
    if (first_layer) {
        imageStore(out_surface, pixel, history_surface_texel(surface.xyz, surface.w, n));
    }
}
