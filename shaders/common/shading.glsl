// The lighting model, shared by the lighting pass (lighting.glsl) and the
// shadow resolve that shades its pixels itself (shadow_resolve.glsl,
// OUTPUT_DIRECT 2): radiance = albedo x (direct + ambient), the classic
// model without 1/pi (light intensities are in these units).
//
// The ambient irradiance is the environment's (its L2 SH irradiance at the
// normal or at the AO pass's bent normal) times the ambient visibility, or
// the uniform `frame.ambient` colour when the flags say so. The includer
// declares, per its variant:
// - HAS_AO: `ambient_visibility` (sampler2D: visibility in r, bent normal
//   x 0.5 + 0.5 in gba);
// - HAS_SSDO (with HAS_AO): `ssdo_irradiance` (sampler2D), which replaces
//   the ambient term;
// - AMBIENT_NONE: no ambient term;
// - otherwise `sky_sh` (vec4[9], the environment's irradiance SH).
// Needs `frame` (FrameData).
#ifndef COMMON_SHADING_GLSL
#define COMMON_SHADING_GLSL

// Flags of the ambient term (crates/passes/src/lighting.rs, `AmbientParams`).
const uint LIGHTING_AO_DIFFUSE = 1u;
const uint LIGHTING_BENT_NORMAL = 2u;
const uint LIGHTING_UNIFORM_AMBIENT = 4u;

#if !defined(AMBIENT_NONE) && !defined(HAS_SSDO)
#define SHADING_READS_SKY 1
// E(n) = sum c_i Y_i(n): the environment's irradiance at unit normal n,
// times `scale`.
vec3 sky_irradiance(vec3 n, float scale) {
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
    return max(e, vec3(0.0)) * scale;
}
#endif

// The radiance of the surface at `pixel` with base colour `albedo` and
// unit normal `n`, lit by `direct` (the lights' shadowed irradiance) and
// the ambient term. `flags` and `sky_intensity` are the pass's push constants.
vec3 shaded_radiance(vec3 albedo, vec3 direct, vec3 n, ivec2 pixel, uint flags, float sky_intensity) {
    float visibility = 1.0;
    vec3 ambient_normal = n;
#ifdef HAS_AO
    vec4 ao = texelFetch(ambient_visibility, pixel, 0);
    visibility = ao.r;
    vec3 bent = ao.gba * 2.0 - 1.0;
    if ((flags & LIGHTING_BENT_NORMAL) != 0u && dot(bent, bent) > 0.25) {
        ambient_normal = normalize(bent);
    }
    if ((flags & LIGHTING_AO_DIFFUSE) != 0u) {
        direct *= visibility;
    }
#endif
    vec3 ambient = vec3(0.0);
#if defined(HAS_SSDO)
    ambient = texelFetch(ssdo_irradiance, pixel, 0).rgb;
#elif !defined(AMBIENT_NONE)
    vec3 irradiance = (flags & LIGHTING_UNIFORM_AMBIENT) != 0u
        ? frame.ambient.rgb
        : sky_irradiance(ambient_normal, sky_intensity);
    ambient = irradiance * visibility;
#endif
    return albedo * (direct + ambient);
}

#endif
