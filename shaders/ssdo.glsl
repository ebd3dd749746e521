// Screen-space directional occlusion (Ritschel et al. 2009), one compute pass.
//
// N directions uniform over the hemisphere of the normal (Hammersley,
// rotated per pixel), each tested at one point with the same occlusion test
// as the hemisphere SSAO (ao_blocked): at distance R by default, which
// detects any crossing within R under the solid assumption; with jitter J
// at a random distance in [(1 - J) R, R] (J = 1: the classic SSDO's random
// offset, which misses more of the far occluders):
// - an open direction gathers the environment's radiance in that direction
//   (the sky texture at the mip whose texel covers the sample's 2 pi / N
//   steradians, so that a few samples do not alias the sun disk), cosine
//   weighted: E_sky = (2 pi / N) sum_open L(w) cos(theta);
// - a blocked direction whose occluder faces the point adds one bounce: the
//   occluder's direct radiance B (albedo x direct light, read from the
//   no-ambient lighting pass that ran before) through the form factor of a
//   patch of area A = pi R^2 / N, F = A cos_p cos_q / (pi d^2), clamped to
//   2 cos(theta) / N, what the sample's solid angle can subtend at most.
//   d and cos_q are taken where the sample's ray crosses the tangent plane of
//   the surface seen at s's pixel (that pixel's own point lies along the
//   camera ray, farther and more oblique: it made the bounce several times
//   too weak beside a wall).
//   B is in the renderer's units (albedo x irradiance, pi times a physical
//   radiance), so B F is an irradiance in the same units as E_sky.
//
// Output: binding 6 visibility (cosine-weighted open fraction) and, with
// AO_BENT_NORMAL, the world bent normal like ssao.glsl; binding 7 (RGBA16F) the irradiance that
// replaces the lighting pass's ambient term, rgb = E_sky + bounce.
#version 460
#include "ao_common.glsl"
#include "environment_common.glsl"

layout(local_size_x = 8, local_size_y = 8) in;
layout(set = 0, binding = 3) uniform sampler2D direct_radiance;
layout(set = 0, binding = 4) uniform sampler2D environment;
layout(set = 0, binding = 6, AO_VALUE_FORMAT) uniform writeonly image2D out_ao;
layout(set = 0, binding = 7, rgba16f) uniform writeonly image2D out_irradiance;

const uint SSDO_BOUNCE = 1u;   // pc.aux bit: add the indirect bounce
const uint SSDO_UNIFORM = 2u;  // pc.aux bit: uniform ambient instead of the sky

void main() {
    ivec2 pixel = ivec2(gl_GlobalInvocationID.xy);
    if (any(greaterThanEqual(uvec2(pixel), pc.size))) {
        return;
    }
    vec4 surface = texelFetch(work_surface, pixel, 0);
    if (!ao_is_surface(surface)) {
        imageStore(out_ao, pixel, AO_BACKGROUND);
        imageStore(out_irradiance, pixel, AO_BACKGROUND_IRRADIANCE);
        return;
    }
    vec3 p = ao_view_position((vec2(pixel) + 0.5) / vec2(pc.size), surface.w);
    vec3 n = ao_view_normal(surface.xyz);
    vec3 t, b;
    orthonormal_basis(n, t, b);
    vec2 time = ao_time_offset();
    float rotation = fract(ao_block_rotation(pixel) + time.x);
    vec2 group = vec2(1.0, 0.0);
    float jitter = fract(ao_bayer4(pixel) + time.y);
    float distance_noise = ao_ign(vec2(pixel) + vec2(37.0, 11.0));
    uint count = pc.samples;
    float solid_angle = 2.0 * AO_PI / float(count);
    // Mip whose texel (at the equator) spans the sample's solid angle.
    vec2 env_size = vec2(textureSize(environment, 0));
    float texel_solid_angle = (2.0 * AO_PI / env_size.x) * (AO_PI / env_size.y);
    float lod = max(0.5 * log2(solid_angle / texel_solid_angle), 0.0);
    ivec2 direct_size = textureSize(direct_radiance, 0);
    bool bounce = (pc.aux & SSDO_BOUNCE) != 0u;
    bool uniform_ambient = (pc.aux & SSDO_UNIFORM) != 0u;
    float r2 = pc.radius * pc.radius;

    vec3 sky = vec3(0.0);
    vec3 indirect = vec3(0.0);
    vec3 open = vec3(0.0);
    float open_cos = 0.0;
    float total_cos = 0.0;
    for (uint i = 0u; i < count; ++i) {
        float u1 = (float(i) + jitter) / float(count);
        vec2 azimuth = ao_azimuth(i, rotation, group);
        float u3 = fract(float(i) * 0.7548776662 + distance_noise);
        // Uniform over the hemisphere: cos(theta) = u1.
        float cos_theta = u1;
        float sin_theta = sqrt(max(1.0 - u1 * u1, 0.0));
        vec3 dir = t * (sin_theta * azimuth.x) + b * (sin_theta * azimuth.y) + n * cos_theta;
        // Tested at R, or at a random distance down to (1 - jitter) R.
        vec3 s = p + dir * (pc.radius * (1.0 - pc.aux_f3 * u3));
        vec2 suv = ao_project(s);
        AoSurface q = ao_surface_at(suv);
        total_cos += cos_theta;
        if (ao_blocked(p, n, s, q, pc.radius)) {
            // The occluder faces p when the ray meets its front side.
            float cos_q = -dot(dir, q.normal);
            if (bounce && cos_q > 1e-3) {
                // Where the ray crosses the occluder's tangent plane: the
                // surface point seen at s's pixel lies along the camera ray,
                // farther and more oblique than where the ray really hits.
                float hit = max(dot(q.position - p, q.normal) / -cos_q, 0.1 * pc.radius);
                // A cos_p cos_q / (pi d^2) with A / pi = R^2 / N.
                float form_factor = min(r2 / float(count) * cos_theta * cos_q / (hit * hit),
                                        2.0 * cos_theta / float(count));
                ivec2 texel = clamp(ivec2(suv * vec2(direct_size)), ivec2(0), direct_size - 1);
                indirect += texelFetch(direct_radiance, texel, 0).rgb * form_factor;
            }
        } else {
            vec3 radiance;
            if (uniform_ambient) {
                // A uniform radiance whose full irradiance is frame.ambient.
                radiance = frame.ambient.rgb / AO_PI;
            } else {
                radiance = textureLod(environment, env_uv(ao_world_direction(dir)), lod).rgb * pc.aux_f2;
            }
            sky += radiance * cos_theta;
            open += dir * cos_theta;
            open_cos += cos_theta;
        }
    }
    vec3 irradiance = sky * solid_angle + indirect * pc.aux_f;
    float visibility = total_cos > 0.0 ? open_cos / total_cos : 1.0;
    vec3 bent = dot(open, open) > 1e-10 ? normalize(open) : n;
#if AO_BENT_NORMAL
    imageStore(out_ao, pixel, vec4(visibility, ao_encode_direction(normalize(ao_world_direction(bent)))));
#else
    imageStore(out_ao, pixel, vec4(visibility));
#endif
    imageStore(out_irradiance, pixel, vec4(irradiance, 1.0));
}
