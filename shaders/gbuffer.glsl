// G-buffer: depth, world normal and base colour (material factor x vertex
// colour x texture) of the visible surfaces,
// plus the view-space z beside the normal (the AO passes read both in one
// fetch; 0, the clear value, marks background).
#version 460
#include "common/frame.glsl"

layout(set = 0, binding = 0) uniform Frame { FrameData frame; };
#ifdef HAS_TEXTURE
layout(set = 1, binding = 0) uniform sampler2D base_color_texture;
#endif

layout(push_constant) uniform Push {
    vec4 base_color;
} pc;

#ifdef STAGE_VERTEX
layout(location = 0) in vec3 in_position;
layout(location = 1) in vec3 in_normal;
layout(location = 2) in vec2 in_uv;
layout(location = 3) in vec4 in_color;
layout(location = 0) out vec3 v_normal;
layout(location = 1) out vec2 v_uv;
layout(location = 2) out float v_view_z;
layout(location = 3) out vec4 v_color;
void main() {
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
layout(location = 0) out vec4 out_normal;
layout(location = 1) out vec4 out_base_color;
void main() {
    vec3 n = normalize(v_normal);
    // Two-sided surfaces: light the side that faces the camera.
    if (!gl_FrontFacing) {
        n = -n;
    }
    // Factor x vertex colour (COLOR_0, white without one) x texture.
    vec4 color = pc.base_color * v_color;
#ifdef HAS_TEXTURE
    color *= texture(base_color_texture, v_uv);
#endif
    // Kept below 0 (a surface) and within half-float range.
    out_normal = vec4(n, clamp(v_view_z, -65000.0, -1e-4));
    out_base_color = vec4(color.rgb, 1.0);
}
#endif
