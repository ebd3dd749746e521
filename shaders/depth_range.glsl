// Depth-range reduction for cascade fitting: the nearest and farthest view
// distance of the visible surfaces, as float bits reduced with unsigned
// atomics (valid because the distances are positive).
//
// One invocation reduces one RANGE_TILE x RANGE_TILE block of depths by
// itself, with no shared memory or barriers (on lavapipe a workgroup
// reducing through shared atomics and barriers cost several times more),
// and adds its extremes with one pair of atomics. It reduces the stored
// depths, not distances: the view distance depends on the depth alone and
// grows with it, so only the two extremes are converted.
#version 460
#include "common/frame.glsl"
#include "common/depth_bounds.glsl"

const int RANGE_TILE = 16;

layout(local_size_x = 64) in;
layout(set = 0, binding = 0) uniform Frame { FrameData frame; };
layout(set = 0, binding = 1) uniform sampler2D gbuffer_depth;
layout(set = 0, binding = 2) buffer Range { uint near_bits; uint far_bits; } range;

// View distance (-z in view space) of stored depth d: inverts
// d = (P[2][2] z + P[3][2]) / (P[2][3] z + P[3][3]) (column-major P), for
// perspective (finite or infinite far) and orthographic projections.
float view_distance(float d) {
    mat4 P = frame.proj;
    float z = (P[3][2] - d * P[3][3]) / (d * P[2][3] - P[2][2]);
    return max(-z, 0.0);
}

void main() {
    ivec2 size = ivec2(frame.viewport.xy);
    int tiles_x = (size.x + RANGE_TILE - 1) / RANGE_TILE;
    int tile = int(gl_GlobalInvocationID.x);
    ivec2 start = ivec2(tile % tiles_x, tile / tiles_x) * RANGE_TILE;
    if (start.y >= size.y) {
        return;
    }
    float nearest, farthest;
    block_depth_bounds(gbuffer_depth, start, min(start + RANGE_TILE, size), nearest, farthest);
    if (nearest <= farthest) {
        atomicMin(range.near_bits, floatBitsToUint(view_distance(nearest)));
        atomicMax(range.far_bits, floatBitsToUint(view_distance(farthest)));
    }
}
