// Ray-traced ambient occlusion (issue 21, crates/passes/src/ao/rtao.rs):
// the quantity every AO method estimates, computed as the ground truth
// (tools/reference) defines it: the cosine-weighted fraction of the
// hemisphere around the normal whose rays meet no geometry within the
// radius R, traced against the scene's acceleration structures instead of
// guessed from the depth buffer. Nothing on screen or off it is missing:
// thin occluders, the underside of a ball, occluders behind the camera.
//
// pc.samples cosine-weighted rays per pixel in the hemisphere method's
// stratified pattern (a Hammersley set whose stratum offset and azimuth
// rotation follow the 4x4 block and move every accumulated frame), so the
// blur and the temporal accumulation treat its noise as they do SSAO's.
// Rays start pc.aux_f off the surface along the normal, from the point the
// pixel's camera ray hits (the working surface's half-float view depth is
// millimetres off from a few metres away), and alpha-masked casters are
// cut out hit by hit, as in the reference.
//
// Output (binding 6, ao_common.glsl's AO_VALUE_FORMAT): r = visibility;
// with AO_BENT_NORMAL, gba = the mean open direction (world) * 0.5 + 0.5.
#version 460
#extension GL_EXT_ray_query : require
#extension GL_EXT_nonuniform_qualifier : require
#include "ao_common.glsl"
#include "common/ray_queries.glsl"

layout(local_size_x = 8, local_size_y = 8) in;
layout(set = 0, binding = 6, AO_VALUE_FORMAT) uniform writeonly image2D out_ao;

// World position of view-space point v (the view matrix is rigid).
vec3 world_position(vec3 v) {
    return transpose(mat3(frame.view)) * (v - frame.view[3].xyz);
}

void main() {
    ivec2 pixel = ivec2(gl_GlobalInvocationID.xy);
    if (any(greaterThanEqual(uvec2(pixel), pc.size))) {
        return;
    }
    vec4 surface = texelFetch(work_surface, pixel, 0);
    if (!ao_is_surface(surface)) {
        imageStore(out_ao, pixel, AO_BACKGROUND);
        return;
    }
    vec2 uv = (vec2(pixel) + 0.5) / vec2(pc.size);
    float offset = pc.aux_f;
    vec3 p = snapped_to_surface(uv, world_position(ao_view_position(uv, surface.w)), offset);
    vec3 n = normalize(surface.xyz);
    vec3 origin = p + n * offset;
    vec3 t, b;
    orthonormal_basis(n, t, b);
    vec2 time = ao_time_offset();
    float rotation = fract(ao_block_rotation(pixel) + time.x);
    float jitter = fract(ao_bayer4(pixel) + time.y);
    vec2 group = vec2(1.0, 0.0);
    uint k = pc.samples;
    uint open = 0u;
    vec3 open_sum = vec3(0.0);
    for (uint i = 0u; i < k; ++i) {
        float u1 = (float(i) + jitter) / float(k);
        vec2 azimuth = ao_azimuth(i, rotation, group);
        // Uniform on the disc, lifted to the hemisphere: cosine-weighted.
        float r = sqrt(u1);
        vec3 dir = t * (r * azimuth.x) + b * (r * azimuth.y) + n * sqrt(max(1.0 - u1, 0.0));
        if (!ray_blocked(origin, dir, pc.radius)) {
            open += 1u;
            open_sum += dir;
        }
    }
    float visibility = float(open) / float(k);
#if AO_BENT_NORMAL
    vec3 bent = dot(open_sum, open_sum) > 1e-8 ? normalize(open_sum) : n;
    imageStore(out_ao, pixel, vec4(visibility, ao_encode_direction(bent)));
#else
    imageStore(out_ao, pixel, vec4(visibility));
#endif
}
