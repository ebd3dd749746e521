// G-buffer: depth, world normal and base colour (material factor x vertex
// colour x texture) of the visible surfaces,
// plus the view-space z beside the normal (the AO passes read both in one
// fetch; 0, the clear value, marks background).
//
// Two ways in: INDIRECT draws come from the device's cluster culling, with
// the material index as the instance index and the materials read from
// one table (factors, texture index, alpha cutoff) with every texture in
// one array; otherwise the CPU draws each material's clusters with its
// factor as a push constant and its texture (HAS_TEXTURE) as set 1.
// ALPHA_MASK cuts out fragments whose alpha is below the cutoff.
//
// MOTION adds a third target, the motion of each visible surface point
// since the previous frame: xy its uv then minus its uv now (the camera's
// motion and its own), z its view-space z then, w 1 where only the camera
// moved it and 2 where its mesh moved too (0: background). A mesh moved
// since the previous frame is listed in `moved` (set 0, binding 2) with
// its vertex range and the transform from where it is to where it was.
#version 460
#include "common/frame.glsl"

layout(set = 0, binding = 0) uniform Frame { FrameData frame; };
#ifdef MOTION
struct MovedMesh {
    uvec4 range;          // x: first vertex, y: vertex count
    mat4 previous_from_now;
};
layout(std430, set = 0, binding = 2) readonly buffer Moved {
    uvec4 moved_count;    // x: meshes listed
    MovedMesh moved[];
};
#endif
#ifdef INDIRECT
#include "common/materials.glsl"
#else
#ifdef HAS_TEXTURE
layout(set = 1, binding = 0) uniform sampler2D base_color_texture;
#endif
layout(push_constant) uniform Push {
    vec4 base_color;
    float alpha_cutoff;
} pc;
#endif

#ifdef STAGE_VERTEX
layout(location = 0) in vec3 in_position;
layout(location = 1) in vec3 in_normal;
layout(location = 2) in vec2 in_uv;
layout(location = 3) in vec4 in_color;
layout(location = 0) out vec3 v_normal;
layout(location = 1) out vec2 v_uv;
layout(location = 2) out float v_view_z;
layout(location = 3) out vec4 v_color;
layout(location = 4) flat out uint v_material;
#ifdef MOTION
layout(location = 5) out vec4 v_previous_clip;
layout(location = 6) out float v_previous_view_z;
layout(location = 7) flat out float v_moved;
#endif
void main() {
    v_material = uint(gl_InstanceIndex);
#ifdef MOTION
    vec3 previous = in_position;
    v_moved = 1.0;
    for (uint i = 0u; i < moved_count.x; ++i) {
        if (uint(gl_VertexIndex) - moved[i].range.x < moved[i].range.y) {
            previous = (moved[i].previous_from_now * vec4(in_position, 1.0)).xyz;
            v_moved = 2.0;
        }
    }
    vec4 previous_view = frame.prev_view * vec4(previous, 1.0);
    v_previous_clip = frame.prev_proj * previous_view;
    v_previous_view_z = previous_view.z;
#endif
    v_normal = in_normal;
    v_uv = in_uv;
    v_color = in_color;
    // Affine in the position, so perspective-correct interpolation is exact.
    v_view_z = (frame.view * vec4(in_position, 1.0)).z;
    gl_Position = frame.view_proj * vec4(in_position, 1.0);
}
#endif

#ifdef STAGE_FRAGMENT
layout(location = 0) in vec3 v_normal;
layout(location = 1) in vec2 v_uv;
layout(location = 2) in float v_view_z;
layout(location = 3) in vec4 v_color;
layout(location = 4) flat in uint v_material;
layout(location = 0) out vec4 out_normal;
layout(location = 1) out vec4 out_base_color;
#ifdef MOTION
layout(location = 5) in vec4 v_previous_clip;
layout(location = 6) in float v_previous_view_z;
layout(location = 7) flat in float v_moved;
layout(location = 2) out vec4 out_motion;
#endif
void main() {
    vec3 n = normalize(v_normal);
    // Two-sided surfaces: light the side that faces the camera.
    if (!gl_FrontFacing) {
        n = -n;
    }
    // Factor x vertex colour (COLOR_0, white without one) x texture.
#ifdef INDIRECT
    MaterialRecord m = materials[v_material];
    vec4 color = material_color(m, v_uv) * v_color;
#define ALPHA_CUTOFF m.alpha_cutoff
#else
    vec4 color = pc.base_color * v_color;
#ifdef HAS_TEXTURE
    color *= texture(base_color_texture, v_uv);
#endif
#define ALPHA_CUTOFF pc.alpha_cutoff
#endif
#ifdef ALPHA_MASK
    if (color.a < ALPHA_CUTOFF) {
        discard;
    }
#endif
    // Kept below 0 (a surface) and within half-float range.
    out_normal = vec4(n, clamp(v_view_z, -65000.0, -1e-4));
    out_base_color = vec4(color.rgb, 1.0);
#ifdef MOTION
    // A point then behind the camera has no place in the previous image.
    if (v_previous_clip.w > 0.0) {
        vec2 uv_before = v_previous_clip.xy / v_previous_clip.w * 0.5 + 0.5;
        vec2 uv_now = gl_FragCoord.xy * frame.viewport.zw;
        out_motion = vec4(uv_before - uv_now, v_previous_view_z, v_moved);
    } else {
        out_motion = vec4(0.0);
    }
#endif
}
#endif
