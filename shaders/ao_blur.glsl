// Ambient-occlusion filters and resolution changes (crates/passes/src/ao/blur.rs).
//
// AO_DOWNSAMPLE  the working surface (ao_common.glsl, `work_surface`) at half
//                resolution: of each 2x2 block of the G-buffer's normal image
//                the texel nearest the camera, so thin foreground objects
//                survive and the half-res surface is a real one. (At full
//                resolution the AO passes read the G-buffer's image itself.)
// AO_BLUR        one direction (pc.aux: 0 x, 1 y) of the separable bilateral
//                blur, a run of BLUR_RUN pixels per invocation: taps -2..2
//                weighted 1/2, 1, 1, 1, 1/2, which sums every residue
//                modulo 4 equally and so cancels the 4x4 dither of the
//                estimators exactly, times a Gaussian in the tap's distance
//                from the centre's tangent plane (relative to the view
//                distance): neighbours on the same surface blend at any
//                slope, across a depth edge they do not.
// AO_UPSAMPLE    half -> full resolution: the four nearest half-res texels,
//                bilinear weights times depth similarity to the full-res
//                pixel; one filtered fetch where all four are similar, and
//                where none is, the one closest in depth.
// HAS_IRRADIANCE also filters SSDO's irradiance image (bindings 4 / 7).
#version 460
#include "ao_common.glsl"

#ifdef AO_BLUR
layout(local_size_x = 64, local_size_y = 1) in;
#else
layout(local_size_x = 8, local_size_y = 8) in;
#endif

#ifdef AO_DOWNSAMPLE
layout(set = 0, binding = 4) uniform sampler2D gbuffer_normal;
layout(set = 0, binding = 6, rgba16f) uniform writeonly image2D out_surface;
#else
layout(set = 0, binding = 3) uniform sampler2D in_ao;
layout(set = 0, binding = 6, AO_VALUE_FORMAT) uniform writeonly image2D out_ao;
#ifdef HAS_IRRADIANCE
layout(set = 0, binding = 4) uniform sampler2D in_irradiance;
layout(set = 0, binding = 7, rgba16f) uniform writeonly image2D out_irradiance;
#endif
#endif
#ifdef AO_UPSAMPLE
// The G-buffer's normal image: the full-resolution surface.
layout(set = 0, binding = 5) uniform sampler2D full_surface;
#endif

#ifdef AO_DOWNSAMPLE
void main() {
    ivec2 pixel = ivec2(gl_GlobalInvocationID.xy);
    if (any(greaterThanEqual(uvec2(pixel), pc.size))) {
        return;
    }
    ivec2 last = textureSize(gbuffer_normal, 0) - 1;
    vec4 best = texelFetch(gbuffer_normal, min(2 * pixel, last), 0);
    for (int k = 1; k < 4; ++k) {
        vec4 s = texelFetch(gbuffer_normal, min(2 * pixel + ivec2(k & 1, k >> 1), last), 0);
        // Nearest: the largest z (closest to 0) among surfaces.
        if (ao_is_surface(s) && (!ao_is_surface(best) || s.w > best.w)) {
            best = s;
        }
    }
    imageStore(out_surface, pixel, best);
}
#endif

#ifdef AO_BLUR
// Each invocation filters a run of BLUR_RUN pixels along the blur axis (a
// define set by crates/passes/src/ao/blur.rs, which dispatches to match), so
// the run's BLUR_RUN + 4 taps are fetched and turned into positions once
// instead of five times. (One pass for both directions through shared
// memory was slower on lavapipe.)
const int BLUR_TAPS = BLUR_RUN + 4;

void main() {
    ivec2 axis = pc.aux == 0u ? ivec2(1, 0) : ivec2(0, 1);
    ivec2 start = ivec2(gl_GlobalInvocationID.xy) * (ivec2(1) + axis * (BLUR_RUN - 1));
    if (any(greaterThanEqual(uvec2(start), pc.size))) {
        return;
    }
    vec2 inv_size = 1.0 / vec2(pc.size);
    ivec2 last = ivec2(pc.size) - 1;
    AO_VALUE value[BLUR_TAPS];
#ifdef HAS_IRRADIANCE
    vec4 value_e[BLUR_TAPS];
#endif
    vec4 surface[BLUR_TAPS];
    vec3 position[BLUR_TAPS];
    for (int j = 0; j < BLUR_TAPS; ++j) {
        // Clamped at the border: the edge texel's weight then doubles, which
        // keeps the result continuous as content leaves the screen.
        ivec2 tap = clamp(start + axis * (j - 2), ivec2(0), last);
        value[j] = AO_VALUE_OF(texelFetch(in_ao, tap, 0));
#ifdef HAS_IRRADIANCE
        value_e[j] = texelFetch(in_irradiance, tap, 0);
#endif
        surface[j] = texelFetch(work_surface, tap, 0);
        position[j] = ao_view_position((vec2(tap) + 0.5) * inv_size, surface[j].w);
    }
    for (int r = 0; r < BLUR_RUN; ++r) {
        ivec2 pixel = start + axis * r;
        if (any(greaterThanEqual(uvec2(pixel), pc.size))) {
            break;
        }
        int c = r + 2;
        AO_VALUE sum = value[c];
#ifdef HAS_IRRADIANCE
        vec4 sum_e = value_e[c];
#endif
        float weight = 1.0;
        if (ao_is_surface(surface[c])) {
            vec3 p = position[c];
            vec3 n = ao_view_normal(surface[c].xyz);
            // Plane-distance tolerance: 0.5% of the view distance (a few
            // pixel footprints), far below any depth edge worth keeping.
            float inv_tolerance = 1.0 / (0.005 * abs(p.z) + 1e-5);
            for (int i = -2; i <= 2; ++i) {
                if (i == 0) {
                    continue;
                }
                int j = c + i;
                float plane = dot(position[j] - p, n) * inv_tolerance;
                // A select, not a product: a background tap's position is
                // not finite.
                float w = ao_is_surface(surface[j]) ? (abs(i) == 2 ? 0.5 : 1.0) * exp(-plane * plane) : 0.0;
                sum += value[j] * w;
#ifdef HAS_IRRADIANCE
                sum_e += value_e[j] * w;
#endif
                weight += w;
            }
        }
        imageStore(out_ao, pixel, vec4(sum / weight));
#ifdef HAS_IRRADIANCE
        imageStore(out_irradiance, pixel, sum_e / weight);
#endif
    }
}
#endif

#ifdef AO_UPSAMPLE
// Here work_surface is the half-resolution surface, pc.size the full resolution.
void main() {
    ivec2 pixel = ivec2(gl_GlobalInvocationID.xy);
    if (any(greaterThanEqual(uvec2(pixel), pc.size))) {
        return;
    }
    float z = texelFetch(full_surface, pixel, 0).w;
    ivec2 half_size = textureSize(work_surface, 0);
    if (z >= 0.0) {
        ivec2 h = min(pixel / 2, half_size - 1);
        imageStore(out_ao, pixel, texelFetch(in_ao, h, 0));
#ifdef HAS_IRRADIANCE
        imageStore(out_irradiance, pixel, texelFetch(in_irradiance, h, 0));
#endif
        return;
    }
    vec2 hp = (vec2(pixel) + 0.5) * 0.5 - 0.5;
    ivec2 base = ivec2(floor(hp));
    vec2 f = hp - vec2(base);
    // The four half-res view z in one gather: (0,1), (1,1), (1,0), (0,0).
    vec2 gather_uv = (vec2(base) + 1.0) / vec2(half_size);
    vec4 depths = textureGather(work_surface, gather_uv, 3);
    const ivec2 offsets[4] = ivec2[4](ivec2(0, 1), ivec2(1, 1), ivec2(1, 0), ivec2(0, 0));
    vec4 similarity;
    float nearest_dz = 1e30;
    int nearest = 3;
    for (int k = 0; k < 4; ++k) {
        float dz = depths[k] >= 0.0 ? 1e30 : abs(depths[k] - z);
        if (dz < nearest_dz) {
            nearest_dz = dz;
            nearest = k;
        }
        float rel = dz / (0.02 * abs(z) + 1e-5);
        similarity[k] = exp(-rel * rel);
    }
    vec4 bilinear = vec4((1.0 - f.x) * f.y, f.x * f.y, f.x * (1.0 - f.y), (1.0 - f.x) * (1.0 - f.y));
    if (all(greaterThan(similarity, vec4(0.95)))) {
        // One surface under all four: plain bilinear filtering.
        vec2 uv = (hp + 0.5) / vec2(half_size);
        imageStore(out_ao, pixel, textureLod(in_ao, uv, 0.0));
#ifdef HAS_IRRADIANCE
        imageStore(out_irradiance, pixel, textureLod(in_irradiance, uv, 0.0));
#endif
        return;
    }
    vec4 w = bilinear * similarity;
    float weight = w.x + w.y + w.z + w.w;
    AO_VALUE sum = AO_VALUE(0.0);
#ifdef HAS_IRRADIANCE
    vec4 sum_e = vec4(0.0);
#endif
    for (int k = 0; k < 4; ++k) {
        ivec2 tap = clamp(base + offsets[k], ivec2(0), half_size - 1);
        float wk = weight > 1e-4 ? w[k] / weight : float(k == nearest);
        sum += AO_VALUE_OF(texelFetch(in_ao, tap, 0)) * wk;
#ifdef HAS_IRRADIANCE
        sum_e += texelFetch(in_irradiance, tap, 0) * wk;
#endif
    }
    imageStore(out_ao, pixel, vec4(sum));
#ifdef HAS_IRRADIANCE
    imageStore(out_irradiance, pixel, sum_e);
#endif
}
#endif
