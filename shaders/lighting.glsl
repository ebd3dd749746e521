// Deferred lighting: for each light, base colour x light colour x max(n.l, 0)
// x visibility, plus base colour x the ambient irradiance (the model and
// its ambient term: common/shading.glsl). Visibility and occlusion are
// inputs of this pass; without them the neutral value 1 is used. Where no
// other pass needs the shadows apart, the resolve shades the pixels itself
// (shadow_resolve.glsl, OUTPUT_DIRECT 2) and this pass does not run.
// Variants:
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

#ifndef LIGHTING_FLOOR
#include "common/shading.glsl"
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
    out_radiance = vec4(shaded_radiance(albedo, direct, n, pixel, pc.flags, pc.sky_intensity), 1.0);
#endif
}
#endif
