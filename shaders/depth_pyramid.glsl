// Depth pyramid for occlusion culling: each texel holds the farthest depth
// (the largest, depth 0 near .. 1 far) of the 2x2 texels below it, so a
// box whose nearest depth lies beyond it is hidden by what was drawn.
// Level 0 reduces the G-buffer depth; level L reduces level L - 1. Level
// sizes halve rounding down (as mip sizes do), so where a source side is
// odd the last destination texel also takes the source's last row or
// column: every source texel is under some destination texel.
//
// The levels live one after another in a buffer of floats
// (shaders/common/depth_pyramid.glsl has the layout), not in mips of an
// image: the culling shader reads a different level in each invocation,
// and plain loads make that portable where per-invocation texel-fetch
// levels are not.
#version 460
#include "common/depth_pyramid.glsl"

layout(local_size_x = 8, local_size_y = 8) in;

layout(set = 0, binding = 0) uniform sampler2D depth;
layout(set = 0, binding = 1) buffer Pyramid { float pyramid[]; };

layout(push_constant) uniform Push {
    uvec2 base;   // size of level 0
    uint level;   // the level written
} pc;

// Depth at `p` of the source: the G-buffer depth for level 0, else the
// level below.
float source_depth(ivec2 p) {
    if (pc.level == 0u) {
        return texelFetch(depth, p, 0).r;
    }
    uint below = pc.level - 1u;
    return pyramid[pyramid_offset(pc.base, below) + uint(p.y) * pyramid_size(pc.base, below).x + uint(p.x)];
}

void main() {
    ivec2 p = ivec2(gl_GlobalInvocationID.xy);
    ivec2 size = ivec2(pyramid_size(pc.base, pc.level));
    if (any(greaterThanEqual(p, size))) {
        return;
    }
    ivec2 source_size = pc.level == 0u
        ? textureSize(depth, 0)
        : ivec2(pyramid_size(pc.base, pc.level - 1u));
    ivec2 last = source_size - 1;
    ivec2 first_texel = 2 * p;
    ivec2 last_texel = min(first_texel + 1, last);
    if (p.x == size.x - 1) {
        last_texel.x = last.x;
    }
    if (p.y == size.y - 1) {
        last_texel.y = last.y;
    }
    float farthest = 0.0;
    bool gathered = pc.level == 0u && last_texel == first_texel + 1;
    if (gathered) {
        // A plain 2x2 block of the G-buffer depth: one gather (the four
        // texels around their shared corner) instead of four fetches.
        vec4 block = textureGather(depth, vec2(first_texel + 1) / vec2(source_size), 0);
        farthest = max(max(block.x, block.y), max(block.z, block.w));
    }
    for (int y = first_texel.y; y <= last_texel.y && !gathered; y++) {
        for (int x = first_texel.x; x <= last_texel.x; x++) {
            farthest = max(farthest, source_depth(ivec2(x, y)));
        }
    }
    pyramid[pyramid_offset(pc.base, pc.level) + uint(p.y) * uint(size.x) + uint(p.x)] = farthest;
}
