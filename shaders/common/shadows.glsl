// Shadow views and lights as the resolve pass reads them.
#ifndef COMMON_SHADOWS_GLSL
#define COMMON_SHADOWS_GLSL

struct ShadowView {
    mat4 view_proj;
    vec4 atlas_rect;   // xy: uv offset of the tile's inner rect, zw: uv size
    vec4 params;       // x: world size of one texel at 1 m (perspective) or anywhere (ortho)
                       // y: 1 for orthographic, 0 for perspective
                       // z: near, w: far (light-space distances)
    vec4 light_axis;   // xyz: view direction of the shadow camera (unit),
                       // w: light-space distance of the nearest caster (>= near)
    vec4 tile;         // xy: inner rect size in texels, z: guard texels beyond the
                       // owned region (cube faces; 0: the view owns its tile),
                       // w: widest PCSS kernel radius the guard allows
};

struct ShadowLight {
    uvec4 info;        // x: first view, y: view count, z: kind (0 none, 1 directional, 2 spot, 3 point)
    vec4 splits_lo;    // cascade far distances (camera view depth) 0..3
    vec4 splits_hi;    // cascade far distances 4..7
    vec4 blend_lo;     // view depth where blending into the next cascade starts, 0..3
    vec4 blend_hi;     // 4..7
    vec4 params;       // x: range (local lights), y: normal offset texels, z: constant bias, w: slope bias
    vec4 position;     // xyz: light position (spot and point), w: source radius
    ivec4 faces_lo;    // point lights: view index of cube faces 0..3 (-1: skipped)
    ivec4 faces_hi;    // faces 4..5
};

const uint SHADOW_NONE = 0u;
const uint SHADOW_DIRECTIONAL = 1u;
const uint SHADOW_SPOT = 2u;
const uint SHADOW_POINT = 3u;

// Cube face of a direction, in the order +X, -X, +Y, -Y, +Z, -Z.
uint cube_face(vec3 d) {
    vec3 a = abs(d);
    if (a.x >= a.y && a.x >= a.z) return d.x >= 0.0 ? 0u : 1u;
    if (a.y >= a.z) return d.y >= 0.0 ? 2u : 3u;
    return d.z >= 0.0 ? 4u : 5u;
}

#endif
