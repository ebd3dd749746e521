// A pixel block's depth bounds, for the passes that reduce the depth
// buffer a block per invocation (light_lists.glsl, depth_range.glsl).
#ifndef COMMON_DEPTH_BOUNDS_GLSL
#define COMMON_DEPTH_BOUNDS_GLSL

// The nearest and farthest stored depth among the surfaces of the pixels
// [first, last) of `depth` (the background, depth 1, left out); near > far
// where the block shows only background.
void block_depth_bounds(sampler2D depth, ivec2 first, ivec2 last, out float near, out float far) {
    near = 1.0;
    far = 0.0;
    for (int y = first.y; y < last.y; ++y) {
        for (int x = first.x; x < last.x; ++x) {
            float d = texelFetch(depth, ivec2(x, y), 0).r;
            if (d < 1.0) {
                near = min(near, d);
                far = max(far, d);
            }
        }
    }
}

#endif
