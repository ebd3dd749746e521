// Filterable shadow maps: one atlas tile's moments from its depth, box
// filtered separably within the tile (taps clamped to its rectangle, so no
// tile reads another's texels).
//
//   PASS 0  each texel of the tile: the moments (common/moments.glsl) of
//           BLUR depth texels along x, averaged, into the 32-bit scratch
//           image (tile coordinates: it holds one tile at a time).
//   PASS 1  each texel: BLUR scratch texels along y, averaged, stored in the
//           moment atlas (16-bit MSM through its quantization).
#version 460
#include "common/moments.glsl"

layout(local_size_x = 8, local_size_y = 8) in;

#ifndef PASS
#define PASS 0
#endif
#ifndef BLUR
#define BLUR 5
#endif
#ifndef MOMENT_FORMAT
#define MOMENT_FORMAT rgba32f
#endif

layout(set = 0, binding = 0) uniform sampler2D atlas_depth;
#if PASS == 0
layout(set = 0, binding = 1, rgba32f) uniform writeonly image2D scratch;
#else
layout(set = 0, binding = 1, rgba32f) uniform readonly image2D scratch;
layout(set = 0, binding = 2, MOMENT_FORMAT) uniform writeonly image2D moments;
#endif

layout(push_constant) uniform Push {
    ivec4 rect;      // the tile's texels: x, y, width, height
    vec4 params;     // its view's params (shadows.glsl ShadowView.params)
    vec2 exponents;  // EVSM warps
} pc;

void main() {
    ivec2 local = ivec2(gl_GlobalInvocationID.xy);
    if (any(greaterThanEqual(local, pc.rect.zw))) {
        return;
    }
    ivec2 at = pc.rect.xy + local;
    int last_x = pc.rect.x + pc.rect.z - 1;
    vec4 sum = vec4(0.0);
    for (int i = -(BLUR / 2); i <= BLUR / 2; ++i) {
#if PASS == 0
        ivec2 tap = ivec2(clamp(at.x + i, pc.rect.x, last_x), at.y);
        float d = moment_depth(pc.params, texelFetch(atlas_depth, tap, 0).r);
        sum += depth_moments(d, pc.exponents);
#else
        ivec2 tap = ivec2(local.x, clamp(local.y + i, 0, pc.rect.w - 1));
        sum += imageLoad(scratch, tap);
#endif
    }
    sum /= float(BLUR);
#if PASS == 0
    imageStore(scratch, local, sum);
#else
    imageStore(moments, at, stored_moments(sum));
#endif
}
