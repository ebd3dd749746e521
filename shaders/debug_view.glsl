// Debug views: turns what the frame already computed into a displayable
// image that replaces the tonemapped one.
//
// Variants (DEBUG_VIEW):
//   0 cascades     each pixel coloured by the cascade of the first
//                  directional light that covers it, chosen from the same
//                  split distances as the shadow resolve
//                  (shaders/shadow_resolve.glsl); the blend band into the next
//                  cascade is mixed, grey beyond the shadow distance
//   1 atlas        the shadow atlas depth (near: bright, empty: black), fitted
//                  into the square in the middle, tile outlines in yellow
//   2 visibility   the shadow mask of one light (white: lit)
//   3 ao           the ambient visibility (white: unoccluded)
//   4 bent normals the AO pass's world-space bent normal (x, y, z as r, g, b)
//   5 light lists  the number of lights in each pixel's tiled light list
//                  (light_lists.glsl) as grey: count / frame lights, white:
//                  every light; sky pixels, listing none, are black
//   6 traced       the hybrid's classification of one light: its visibility
//                  as grey, red where the lookup was traced
// Values are written so that the stored sRGB bytes equal the value shown
// (0.5 grey stores 128).
#version 460
#include "common/frame.glsl"
#include "common/shadows.glsl"
#include "common/fullscreen.glsl"

#ifndef DEBUG_VIEW
#define DEBUG_VIEW 0
#endif

#ifdef STAGE_FRAGMENT
layout(set = 0, binding = 0) uniform Frame { FrameData frame; };
#if DEBUG_VIEW == 0 || DEBUG_VIEW == 1
layout(set = 0, binding = 1) readonly buffer Views { ShadowView views[]; };
layout(set = 0, binding = 2) readonly buffer Lights { ShadowLight shadow_lights[]; };
#endif
#if DEBUG_VIEW == 0
layout(set = 0, binding = 3) uniform sampler2D gbuffer_depth;
layout(set = 0, binding = 4) uniform sampler2D gbuffer_normal;
#endif
#if DEBUG_VIEW == 1 || DEBUG_VIEW == 3 || DEBUG_VIEW == 4
layout(set = 0, binding = 5) uniform sampler2D source;
#endif
#if DEBUG_VIEW == 2 || DEBUG_VIEW == 6
layout(set = 0, binding = 6) uniform sampler2DArray shadow_mask;
#endif
#if DEBUG_VIEW == 6
// The hybrid's traced lookups, laid out like the mask (1: traced).
layout(set = 0, binding = 5) uniform sampler2DArray traced_lookups;
#endif
#if DEBUG_VIEW == 5
#define LIGHT_LISTS_BINDING 7
#endif
#include "common/light_lists.glsl"

layout(push_constant) uniform Push {
    uint light_count;  // lights in the shadow light list
    uint light;        // visibility: the light shown
    uint view_count;   // shadow views
    uint pad;
} pc;

layout(location = 0) in vec2 v_uv;
layout(location = 0) out vec4 out_color;

// The render target encodes to sRGB: write the linear value of `c` so the
// stored bytes are `c`.
vec3 decode_srgb(vec3 c) {
    c = clamp(c, 0.0, 1.0);
    return mix(pow((c + 0.055) / 1.055, vec3(2.4)), c / 12.92, lessThanEqual(c, vec3(0.04045)));
}

vec3 palette(uint i) {
    const vec3 colors[8] = vec3[8](
        vec3(0.90, 0.25, 0.20), vec3(0.25, 0.75, 0.30), vec3(0.25, 0.45, 0.95), vec3(0.95, 0.85, 0.20),
        vec3(0.85, 0.35, 0.85), vec3(0.20, 0.85, 0.85), vec3(0.95, 0.55, 0.15), vec3(0.55, 0.35, 0.90));
    return colors[min(i, 7u)];
}

void main() {
    ivec2 pixel = ivec2(gl_FragCoord.xy);
    vec3 c = vec3(0.0);
#if DEBUG_VIEW == 0
    float depth = texelFetch(gbuffer_depth, pixel, 0).r;
    if (depth >= 1.0) {
        c = vec3(0.08);
    } else {
        vec3 p = world_from_depth(frame.inv_view_proj, (vec2(pixel) + 0.5) * frame.viewport.zw, depth);
        float view_depth = -(frame.view * vec4(p, 1.0)).z;
        vec3 n = normalize(texelFetch(gbuffer_normal, pixel, 0).xyz);
        float shade = 0.55 + 0.45 * abs(dot(n, normalize(vec3(0.3, 1.0, 0.2))));
        uint li = pc.light_count;
        for (uint i = 0u; i < pc.light_count; ++i) {
            if (shadow_lights[i].info.z == SHADOW_DIRECTIONAL && shadow_lights[i].info.y > 0u) {
                li = i;
                break;
            }
        }
        c = vec3(0.35);
        if (li < pc.light_count) {
            uint count = shadow_lights[li].info.y;
            vec4 s_lo = shadow_lights[li].splits_lo, s_hi = shadow_lights[li].splits_hi;
            vec4 b_lo = shadow_lights[li].blend_lo, b_hi = shadow_lights[li].blend_hi;
            uint cascade = 8u;
            float split = 0.0, blend = 0.0;
            for (uint k = 0u; k < 8u; ++k) {
                split = k < 4u ? s_lo[k] : s_hi[k - 4u];
                blend = k < 4u ? b_lo[k] : b_hi[k - 4u];
                if (k >= count || view_depth <= split) {
                    cascade = k;
                    break;
                }
            }
            if (cascade < count) {
                c = palette(cascade);
                float band = split - blend;
                if (cascade + 1u < count && band > 0.0 && view_depth > blend) {
                    c = mix(c, palette(cascade + 1u), 0.5 * clamp((view_depth - blend) / band, 0.0, 1.0));
                }
            }
        }
        c *= shade;
    }
#elif DEBUG_VIEW == 1
    vec2 size = frame.viewport.xy;
    float side = min(size.x, size.y);
    vec2 a = (gl_FragCoord.xy - 0.5 * (size - side)) / side;
    if (any(lessThan(a, vec2(0.0))) || any(greaterThanEqual(a, vec2(1.0)))) {
        c = vec3(0.1);
    } else {
        ivec2 texels = textureSize(source, 0);
        float d = texelFetch(source, ivec2(a * vec2(texels)), 0).r;
        c = vec3(d >= 1.0 ? 0.0 : pow(clamp(1.0 - d, 0.0, 1.0), 0.35));
        // Outlines of the tiles' inner rectangles, about one screen pixel wide.
        float px = 1.0 / side;
        for (uint i = 0u; i < pc.view_count; ++i) {
            vec4 r = views[i].atlas_rect;
            vec2 lo = r.xy, hi = r.xy + r.zw;
            bool inside = all(greaterThanEqual(a, lo - px)) && all(lessThanEqual(a, hi + px));
            bool interior = all(greaterThan(a, lo + px)) && all(lessThan(a, hi - px));
            if (inside && !interior) {
                c = vec3(1.0, 0.85, 0.1);
            }
        }
    }
#elif DEBUG_VIEW == 2
    float v = texelFetch(shadow_mask, ivec3(pixel, int(pc.light / 4u)), 0)[pc.light % 4u];
    c = vec3(v);
#elif DEBUG_VIEW == 6
    ivec3 at = ivec3(pixel, int(pc.light / 4u));
    float v = texelFetch(shadow_mask, at, 0)[pc.light % 4u];
    bool traced = texelFetch(traced_lookups, at, 0)[pc.light % 4u] > 0.5;
    c = traced ? mix(vec3(v), vec3(1.0, 0.1, 0.05), 0.7) : vec3(v);
#elif DEBUG_VIEW == 3
    c = vec3(texture(source, v_uv).r);
#elif DEBUG_VIEW == 5
    LightCursor cursor = light_cursor(pixel, frame.viewport.x, frame.counts.x);
    uint i, count = 0u;
    while (next_light(cursor, i)) {
        count += 1u;
    }
    c = vec3(float(count) / float(max(frame.counts.x, 1u)));
#else
    c = texture(source, v_uv).gba;
#endif
    out_color = vec4(decode_srgb(c), 1.0);
}
#endif
