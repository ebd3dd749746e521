// Deferred lighting: for each light, base colour x light colour x max(n.l, 0)
// x visibility, plus base colour x the ambient irradiance. Visibility and
// occlusion are inputs of this pass; without them the neutral value 1 is used.
//
// The ambient irradiance is the environment's (the sky's L2 SH irradiance,
// evaluated at the normal or at the ambient-occlusion pass's bent normal)
// times the ambient visibility, or the uniform `ambient` colour when the
// push constant says so. Variants:
// - HAS_AO: ambient visibility (r) and bent normal (gba) from the AO pass;
//   with LIGHTING_AO_DIFFUSE set the direct light is multiplied by it too;
// - HAS_SSDO (with HAS_AO): SSDO's directional irradiance replaces the
//   ambient term (it already holds the sky through visible directions and
//   the bounce);
// - AMBIENT_NONE: no ambient term at all (the direct light SSDO bounces);
// - LIGHT_LISTS: only the lights in the pixel's tiled light list
//   (light_lists.glsl) are evaluated; the others add exactly nothing;
// - HAS_DIRECT_LIGHT: the shadow resolve already summed the shadowed direct
//   light (shadow_resolve.glsl, OUTPUT_DIRECT): it is read, not computed.
#version 460
#include "common/fullscreen.glsl"
#include "common/frame.glsl"
#include "common/lights.glsl"

#ifdef STAGE_FRAGMENT
layout(set = 0, binding = 0) uniform Frame { FrameData frame; };
layout(set = 0, binding = 1) readonly buffer Lights { GpuLight lights[]; };
layout(set = 0, binding = 2) uniform sampler2D gbuffer_depth;
layout(set = 0, binding = 3) uniform sampler2D gbuffer_normal;
layout(set = 0, binding = 4) uniform sampler2D gbuffer_base_color;
#ifdef HAS_SHADOW_MASK
// One visibility value per shadowing light, packed 4 per texel in layers.
layout(set = 0, binding = 5) uniform sampler2DArray shadow_mask;
#endif
#ifdef HAS_DIRECT_LIGHT
// The direct irradiance of all lights with their shadows (rgb).
layout(set = 0, binding = 10) uniform sampler2D direct_light;
#endif
#ifdef HAS_AO
layout(set = 0, binding = 6) uniform sampler2D ambient_visibility;
#endif
#if !defined(LIGHTING_FLOOR) && !defined(AMBIENT_NONE) && !defined(HAS_SSDO)
// Irradiance SH coefficients of the environment (environment.glsl).
layout(set = 0, binding = 7) readonly buffer Sky { vec4 sky_sh[9]; };
#endif
#ifdef HAS_SSDO
layout(set = 0, binding = 8) uniform sampler2D ssdo_irradiance;
#endif
#ifdef LIGHT_LISTS
#define LIGHT_LISTS_BINDING 9
#endif
#include "common/light_lists.glsl"

// flags: see crates/passes/src/lighting.rs (`AmbientParams`).
layout(push_constant) uniform Push {
    uint flags;
    float sky_intensity;
} pc;
const uint LIGHTING_AO_DIFFUSE = 1u;
const uint LIGHTING_BENT_NORMAL = 2u;
const uint LIGHTING_UNIFORM_AMBIENT = 4u;

layout(location = 0) in vec2 v_uv;
layout(location = 0) out vec4 out_radiance;

float light_visibility(uint i, ivec2 pixel) {
#ifdef HAS_SHADOW_MASK
    vec4 packed = texelFetch(shadow_mask, ivec3(pixel, int(i / 4u)), 0);
    return packed[i % 4u];
#else
    return 1.0;
#endif
}

#if !defined(LIGHTING_FLOOR) && !defined(AMBIENT_NONE) && !defined(HAS_SSDO)
// E(n) = sum c_i Y_i(n): the environment's irradiance at unit normal n.
vec3 sky_irradiance(vec3 n) {
    vec3 e = sky_sh[0].rgb * 0.282095
        + sky_sh[1].rgb * (0.488603 * n.y)
        + sky_sh[2].rgb * (0.488603 * n.z)
        + sky_sh[3].rgb * (0.488603 * n.x)
        + sky_sh[4].rgb * (1.092548 * n.x * n.y)
        + sky_sh[5].rgb * (1.092548 * n.y * n.z)
        + sky_sh[6].rgb * (0.315392 * (3.0 * n.z * n.z - 1.0))
        + sky_sh[7].rgb * (1.092548 * n.x * n.z)
        + sky_sh[8].rgb * (0.546274 * (n.x * n.x - n.y * n.y));
    // L2 ringing can dip below zero opposite a bright sun.
    return max(e, vec3(0.0)) * pc.sky_intensity;
}
#endif

void main() {
    ivec2 pixel = ivec2(gl_FragCoord.xy);
    float depth = texelFetch(gbuffer_depth, pixel, 0).r;
#ifdef LIGHTING_FLOOR
    // The benchmark's floor: read the same G-buffer texels and write the
    // output, with none of the lighting math.
    out_radiance = vec4(texelFetch(gbuffer_normal, pixel, 0).xyz + texelFetch(gbuffer_base_color, pixel, 0).rgb, depth);
#else
    if (depth >= 1.0) {
        out_radiance = vec4(frame.background.rgb, 1.0);
        return;
    }
    vec3 p = world_from_depth(frame.inv_view_proj, (vec2(pixel) + 0.5) * frame.viewport.zw, depth);
    vec3 n = normalize(texelFetch(gbuffer_normal, pixel, 0).xyz);
    vec3 albedo = texelFetch(gbuffer_base_color, pixel, 0).rgb;

#ifdef HAS_DIRECT_LIGHT
    vec3 direct = texelFetch(direct_light, pixel, 0).rgb;
#else
    vec3 direct = vec3(0.0);
    LightCursor cursor = light_cursor(pixel, frame.viewport.x, frame.counts.x);
    uint i;
    while (next_light(cursor, i)) {
        vec3 irradiance = light_irradiance(lights[i], p, n);
        if (any(greaterThan(irradiance, vec3(0.0)))) {
            direct += irradiance * light_visibility(i, pixel);
        }
    }
#endif
    float visibility = 1.0;
    vec3 ambient_normal = n;
#ifdef HAS_AO
    vec4 ao = texelFetch(ambient_visibility, pixel, 0);
    visibility = ao.r;
    vec3 bent = ao.gba * 2.0 - 1.0;
    if ((pc.flags & LIGHTING_BENT_NORMAL) != 0u && dot(bent, bent) > 0.25) {
        ambient_normal = normalize(bent);
    }
    if ((pc.flags & LIGHTING_AO_DIFFUSE) != 0u) {
        direct *= visibility;
    }
#endif
    vec3 ambient = vec3(0.0);
#if defined(HAS_SSDO)
    ambient = texelFetch(ssdo_irradiance, pixel, 0).rgb;
#elif !defined(AMBIENT_NONE)
    vec3 irradiance = (pc.flags & LIGHTING_UNIFORM_AMBIENT) != 0u ? frame.ambient.rgb : sky_irradiance(ambient_normal);
    ambient = irradiance * visibility;
#endif
    // The classic model: no 1/pi, light intensities are in these units.
    out_radiance = vec4(albedo * (direct + ambient), 1.0);
#endif
}
#endif
