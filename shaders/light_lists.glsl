// Tiled light lists: for each LIGHT_TILE x LIGHT_TILE-pixel screen tile, a bitmask of
// the lights that can reach a visible surface in it (bit i of word i / 32:
// light i). The shadow resolve and the lighting pass visit only those
// lights, so a pixel pays for the few lights around it, not for all.
//
// A tile's visible surfaces lie in the piece of its frustum between their
// nearest and farthest depth: the hull of eight unprojected corners. A
// light is kept when its range sphere touches that hull's box and, for a
// spot, its cone touches the hull's bounding sphere; directional lights
// reach everywhere. Both tests are conservative, so a light left out
// contributes exactly nothing to any pixel of the tile (its attenuation is
// zero there), and skipping it changes no lit pixel.
#version 460
#include "common/frame.glsl"
#include "common/lights.glsl"
#include "common/light_lists.glsl"
#include "common/depth_bounds.glsl"

// One invocation per tile: it reads the tile's depths itself and writes
// the tile's words, so there is no shared memory and no barrier (a
// workgroup reduction with barriers cost lavapipe several times more).
layout(local_size_x = 8, local_size_y = 8) in;

layout(set = 0, binding = 0) uniform Frame { FrameData frame; };
layout(set = 0, binding = 1) readonly buffer Lights { GpuLight lights[]; };
layout(set = 0, binding = 2) uniform sampler2D gbuffer_depth;
layout(set = 0, binding = 3) writeonly buffer Tiles { uint tile_words[]; };

// Rounding slack for the bounds: reconstructed points may land a few ulps
// outside the hull of the corners.
const float SLACK = 1e-4;

bool sphere_touches_box(vec3 centre, float radius, vec3 lo, vec3 hi) {
    vec3 d = max(max(lo - centre, centre - hi), vec3(0.0));
    return dot(d, d) <= radius * radius;
}

// A cone (apex, unit axis, half-angle with cosine c, sine s) against a
// sphere: the sphere's distance from the cone's side, or behind the apex.
bool cone_touches_sphere(vec3 apex, vec3 axis, float c, float s, vec3 centre, float radius) {
    vec3 v = centre - apex;
    float along = dot(v, axis);
    float across = sqrt(max(dot(v, v) - along * along, 0.0));
    float outside = c * across - s * along;
    return outside <= radius && along >= -radius;
}

bool light_reaches(GpuLight light, vec3 lo, vec3 hi, vec3 centre, float radius) {
    uint kind = uint(light.direction_kind.w);
    if (kind == LIGHT_DIRECTIONAL) {
        return true;
    }
    vec3 position = light.position_range.xyz;
    float range = light.position_range.w;
    if (range > 0.0 && !sphere_touches_box(position, range * (1.0 + SLACK), lo, hi)) {
        return false;
    }
    if (kind == LIGHT_SPOT) {
        float c = clamp(light.cone.x, -1.0, 1.0);
        float s = sqrt(max(1.0 - c * c, 0.0));
        return cone_touches_sphere(position, normalize(light.direction_kind.xyz), c, s, centre, radius);
    }
    return true;
}

void main() {
    uvec2 tile = gl_GlobalInvocationID.xy;
    uvec2 size = uvec2(frame.viewport.xy);
    uvec2 first = tile * uint(LIGHT_TILE);
    if (any(greaterThanEqual(first, size))) {
        return;
    }
    uvec2 last = min(first + uint(LIGHT_TILE), size);
    float near, far;
    block_depth_bounds(gbuffer_depth, ivec2(first), ivec2(last), near, far);
    uint words = light_list_words(frame.counts.x);
    uint base = light_list_base(ivec2(first), frame.viewport.x, frame.counts.x);
    if (near > far) {
        // Sky only: no surface for any light to reach.
        for (uint w = 0u; w < words; ++w) {
            tile_words[base + w] = 0u;
        }
        return;
    }
    vec2 lo_uv = vec2(first) * frame.viewport.zw;
    vec2 hi_uv = vec2(last) * frame.viewport.zw;
    vec3 lo = vec3(1e30), hi = vec3(-1e30);
    vec3 corners[8];
    for (uint i = 0u; i < 8u; ++i) {
        vec2 uv = vec2((i & 1u) != 0u ? hi_uv.x : lo_uv.x, (i & 2u) != 0u ? hi_uv.y : lo_uv.y);
        corners[i] = world_from_depth(frame.inv_view_proj, uv, (i & 4u) != 0u ? far : near);
        lo = min(lo, corners[i]);
        hi = max(hi, corners[i]);
    }
    vec3 centre = 0.5 * (lo + hi);
    float radius = 0.0;
    for (uint i = 0u; i < 8u; ++i) {
        radius = max(radius, distance(centre, corners[i]));
    }
    vec3 pad = (abs(lo) + abs(hi) + radius) * SLACK;
    lo -= pad;
    hi += pad;
    radius += length(pad);
    for (uint w = 0u; w < words; ++w) {
        uint bits = 0u;
        uint end = min(frame.counts.x - w * 32u, 32u);
        for (uint b = 0u; b < end; ++b) {
            if (light_reaches(lights[w * 32u + b], lo, hi, centre, radius)) {
                bits |= 1u << b;
            }
        }
        tile_words[base + w] = bits;
    }
}
