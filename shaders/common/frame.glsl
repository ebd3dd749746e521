// Per-frame camera data shared by every pass (set 0, binding 0 by convention).
#ifndef COMMON_FRAME_GLSL
#define COMMON_FRAME_GLSL

struct FrameData {
    mat4 view;
    mat4 proj;
    mat4 view_proj;
    mat4 inv_view_proj;
    vec4 camera_position; // xyz: world position
    vec4 viewport;        // xy: size in pixels, zw: 1 / size
    vec4 ambient;         // rgb: ambient radiance, a: exposure
    vec4 background;      // rgb: radiance where no surface is
    uvec4 counts;         // x: light count, y and z: the AO and shadow histories' frame
                          // indices (0: none), w: meshes moved since the previous frame
    mat4 prev_view;       // the previous frame's camera (this frame's without one)
    mat4 prev_proj;
};

// World position of the surface seen at uv (0..1) with depth d (0..1).
vec3 world_from_depth(mat4 inv_view_proj, vec2 uv, float d) {
    vec4 clip = vec4(uv * 2.0 - 1.0, d, 1.0);
    vec4 world = inv_view_proj * clip;
    return world.xyz / world.w;
}

#endif
