// Shadow map depth: scene positions into one atlas tile. Depth only, no
// fragment stage; the hardware slope-scaled bias is dynamic state.
//
// ALPHA_MASK casters (foliage) have a fragment stage that cuts out what
// the G-buffer cuts out: alpha = factor x vertex colour x texture, below
// the material's cutoff. With INDIRECT the material index is the instance
// index and the materials come from the table and texture array the
// G-buffer's device path binds; otherwise the CPU pushes the material's
// factor and cutoff and binds its texture (HAS_TEXTURE) as set 0.
#version 460

layout(push_constant) uniform Push {
    mat4 view_proj;
#if defined(ALPHA_MASK) && !defined(INDIRECT)
    vec4 base_color;
    float alpha_cutoff;
#endif
} pc;

#if defined(STAGE_FRAGMENT) && defined(EMPTY_FRAGMENT)
// The benchmark's floor: a fragment stage that does nothing.
void main() {}
#endif

#ifdef STAGE_VERTEX
layout(location = 0) in vec3 in_position;
#ifdef ALPHA_MASK
layout(location = 2) in vec2 in_uv;
layout(location = 3) in vec4 in_color;
layout(location = 0) out vec2 v_uv;
layout(location = 1) out float v_alpha;
layout(location = 2) flat out uint v_material;
#endif
void main() {
#ifdef ALPHA_MASK
    v_uv = in_uv;
    v_alpha = in_color.a;
    v_material = uint(gl_InstanceIndex);
#endif
    gl_Position = pc.view_proj * vec4(in_position, 1.0);
}
#endif

#if defined(STAGE_FRAGMENT) && defined(ALPHA_MASK)
#ifdef INDIRECT
#include "common/materials.glsl"
#elif defined(HAS_TEXTURE)
// Set 0 here: the masked layout has no frame set.
layout(set = 0, binding = 0) uniform sampler2D base_color_texture;
#endif
layout(location = 0) in vec2 v_uv;
layout(location = 1) in float v_alpha;
layout(location = 2) flat in uint v_material;
void main() {
#ifdef INDIRECT
    MaterialRecord m = materials[v_material];
    float alpha = material_color(m, v_uv).a * v_alpha;
    float cutoff = m.alpha_cutoff;
#else
    float alpha = pc.base_color.a * v_alpha;
#ifdef HAS_TEXTURE
    alpha *= texture(base_color_texture, v_uv).a;
#endif
    float cutoff = pc.alpha_cutoff;
#endif
    if (alpha < cutoff) {
        discard;
    }
}
#endif
