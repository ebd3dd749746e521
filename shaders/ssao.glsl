// Screen-space ambient occlusion: one compute pass per method, chosen by a
// define, all estimating the same quantity as the ground truth:
// visibility = 1 - (cosine-weighted fraction of the hemisphere around the
// normal whose rays hit geometry within `radius`).
//
// AO_HEMISPHERE  cosine-weighted rays (Malley), each tested at pc.aux evenly
//                spaced points up to R (optionally jittered towards p); rays
//                leaving the screen are left out; under the depth
//                buffer's solid-behind-surfaces assumption a point behind the
//                surface means the ray crossed it (see ao_blocked). Gives a
//                bent normal.
// AO_DISC        ray-free obscurance from taps on the projected disc of
//                radius R (Alchemy/SAO family) with a smooth falloff,
//                rescaled to the meaning above (see `disc`).
// AO_HORIZON     GTAO: S slices x T steps per side, the two horizon angles
//                per slice and the analytic cosine-weighted visible arc.
//                Gives a bent normal.
//
// AO_FLOOR       the benchmark's floor: the same read and write, no estimate.
//
// Output (binding 6, ao_common.glsl's AO_VALUE_FORMAT): r = visibility; with
// AO_BENT_NORMAL, gba = world bent normal * 0.5 + 0.5 (the normal itself
// where the method has no bent normal).
#version 460
#include "ao_common.glsl"

layout(local_size_x = 8, local_size_y = 8) in;
layout(set = 0, binding = 6, AO_VALUE_FORMAT) uniform writeonly image2D out_ao;

// The largest screen-space kernel, as a fraction of the image height: very
// close surfaces would otherwise read far across the screen (and the cache).
// Beyond it the radius shrinks, which is documented in ao/mod.rs.
const float MAX_KERNEL_FRACTION = 0.25;

float kernel_pixels(vec3 p) {
    return min(pc.radius * ao_pixels_per_unit(p), MAX_KERNEL_FRACTION * float(pc.size.y));
}

// View vector (towards the eye) of view-space point p.
vec3 view_vector(vec3 p) {
    return frame.proj[2][3] == 0.0 ? vec3(0.0, 0.0, 1.0) : normalize(-p);
}

#ifdef AO_HEMISPHERE
float hemisphere(vec3 p, vec3 n, ivec2 pixel, out vec3 bent) {
    vec3 t, b;
    orthonormal_basis(n, t, b);
    vec2 time = ao_time_offset();
    float rotation = fract(ao_block_rotation(pixel) + time.x);
    vec2 group = vec2(1.0, 0.0);
    float jitter = fract(ao_bayer4(pixel) + time.y);
    float distance_noise = ao_ign(vec2(pixel) + vec2(37.0, 11.0));
    uint k = pc.samples;
    float occluded = 0.0;
    float known = 0.0;
    vec3 open = vec3(0.0);
    for (uint i = 0u; i < k; ++i) {
        // Hammersley point: u1 offset within its stratum by the 4x4 dither,
        // the azimuth rotated by the matching 4x4 rotation
        // (ao_block_rotation).
        float u1 = (float(i) + jitter) / float(k);
        vec2 azimuth = ao_azimuth(i, rotation, group);
        float u3 = fract(float(i) * 0.7548776662 + distance_noise);
        // Uniform on the disc, lifted to the hemisphere: cosine-weighted.
        float r = sqrt(u1);
        vec3 dir = t * (r * azimuth.x) + b * (r * azimuth.y) + n * sqrt(max(1.0 - u1, 0.0));
        // Under the solid assumption a point behind a visible surface means
        // the ray crossed one: the point at R (jitter 0, the default) finds
        // thick occluders, the nearer ones thin occluders it would pass
        // through; jitter shortens each ray towards p.
        float reach = pc.radius * (1.0 - pc.aux_f3 * u3);
        bool blocked = false;
        bool unknown = false;
        // pc.aux points per ray, evenly spaced up to its length: an
        // occluder thinner than their spacing can still be passed through.
        // A ray that leaves the screen before any point is blocked says
        // nothing and is left out of the average.
        for (uint j = 1u; j <= pc.aux && !blocked && !unknown; ++j) {
            vec3 s = p + dir * (reach * float(j) / float(pc.aux));
            vec4 clip = frame.proj * vec4(s, 1.0);
            vec2 uv = clip.xy / clip.w * 0.5 + 0.5;
            unknown = clip.w <= 0.0 || !ao_on_screen(uv);
            blocked = !unknown && ao_blocked(p, n, s, ao_surface_at(uv), pc.radius);
        }
        if (unknown) {
            continue;
        }
        known += 1.0;
        if (blocked) {
            occluded += 1.0;
        } else {
            open += dir;
        }
    }
    bent = dot(open, open) > 1e-8 ? normalize(open) : n;
    return known > 0.0 ? 1.0 - occluded / known : 1.0;
}
#endif

#ifdef AO_DISC
// Obscurance from disc taps: each tap q at v = q - p within R counts
// f(|v|) * s^2 with s = max(n.v/|v| - beta, 0) / (1 - beta), the sine of
// q's elevation over the tangent plane (debiased), and f = 1 - |v|^2/R^2.
// sin^2 of a horizon's elevation is exactly the cosine-weighted occluded
// fraction below it; averaging taps instead of taking each direction's
// maximum underestimates, and the falloff lowers the mean again, so the mean
// is scaled by DISC_SCALE. At the foot of a wall seen face-on (truly 0.5
// occluded) half the taps lie on the wall with mean s^2 = 1/2 and mean
// f = 1/2, which asks for 4; against the ray-traced reference (mean absolute
// error on crevices, room and bench at 256x256) 8 fits best, because
// foreshortened occluders put fewer and lower taps on the wall.
const float DISC_BETA = 0.05;
const float DISC_SCALE = 8.0;

float disc(vec3 p, vec3 n, ivec2 pixel) {
    float r_px = kernel_pixels(p);
    vec2 time = ao_time_offset();
    float rotation = 2.0 * AO_PI * fract(ao_ign(vec2(pixel)) + time.x);
    float jitter = fract(ao_bayer4(pixel) + time.y);
    float r2 = pc.radius * pc.radius;
    uint k = pc.samples;
    float sum = 0.0;
    for (uint i = 0u; i < k; ++i) {
        // Golden-angle spiral, uniform over the disc's area.
        float angle = (float(i) + 0.5) * 2.39996323 + rotation;
        float rr = max(r_px * sqrt((float(i) + jitter) / float(k)), 1.0);
        vec2 uv = (vec2(pixel) + 0.5 + vec2(cos(angle), sin(angle)) * rr) / vec2(pc.size);
        if (!ao_on_screen(uv)) {
            continue; // off screen: nothing known, counted as open
        }
        ivec2 texel = ivec2(uv * vec2(pc.size));
        vec4 q = texelFetch(work_surface, texel, 0);
        if (!ao_is_surface(q)) {
            continue;
        }
        vec3 v = ao_view_position((vec2(texel) + 0.5) / vec2(pc.size), q.w) - p;
        float vv = dot(v, v);
        if (vv >= r2 || vv < 1e-12) {
            continue; // beyond the radius: ignored (no halos)
        }
        float s = max(dot(v, n) * inversesqrt(vv) - DISC_BETA, 0.0) / (1.0 - DISC_BETA);
        sum += (1.0 - vv / r2) * s * s;
    }
    return 1.0 - min(1.0, DISC_SCALE * sum / float(k));
}
#endif

#ifdef AO_HORIZON
// GTAO (Jimenez et al. 2016). Per slice through the view vector: march both
// sides in screen space, keep the highest horizon (cosine to the view
// vector) among surface points within R, clamp the horizons to the
// hemisphere of the normal projected into the slice, and integrate
// cos(theta - n) |sin theta| analytically over the visible arc; weighting by
// the projected normal's length makes the slice average the cosine-weighted
// visible fraction. With a few slices that average only equals 1 for an open
// plane in expectation (pixels above 1 clamp, so the blur would darken), so
// it is divided by what the same slices see unoccluded: exactly 1 on open
// planes, the same limit otherwise. Points beyond R are ignored (faded over the last 10% of
// R so that the result does not flicker at the boundary).
float horizon(vec3 p, vec3 n, ivec2 pixel, out vec3 bent) {
    vec3 v = view_vector(p);
    uint slices = max(pc.aux, 1u);
    uint steps = max(pc.samples / (2u * slices), 1u);
    float r_px = kernel_pixels(p);
    vec2 time = ao_time_offset();
    float slice_noise = fract(ao_ign(vec2(pixel)) + time.x);
    float step_noise = fract(ao_bayer4(pixel) + time.y);
    float visibility = 0.0;
    float open_sum = 0.0;
    vec3 bent_sum = vec3(0.0);
    const float HALF_PI = 0.5 * AO_PI;
    for (uint slice = 0u; slice < slices; ++slice) {
        float phi = (float(slice) + slice_noise) / float(slices) * AO_PI;
        vec2 dir_px = vec2(cos(phi), sin(phi));
        // A screen direction (x right, y down) at constant depth is this
        // view-space direction (y up), so the slice plane is span(dir3, v).
        vec3 dir3 = vec3(dir_px.x, -dir_px.y, 0.0);
        vec3 ortho = normalize(dir3 - v * dot(dir3, v));
        vec3 axis = cross(ortho, v);
        vec3 proj_n = n - axis * dot(n, axis);
        float proj_len = length(proj_n);
        float cos_n = clamp(dot(proj_n, v) / max(proj_len, 1e-6), -1.0, 1.0);
        float n_angle = (dot(proj_n, ortho) < 0.0 ? -1.0 : 1.0) * acos(cos_n);
        float low_pos = cos(n_angle + HALF_PI);
        float low_neg = cos(n_angle - HALF_PI);
        float cos_pos = low_pos;
        float cos_neg = low_neg;
        for (uint j = 0u; j < steps; ++j) {
            // Quadratic spacing: dense near the pixel, where occluders
            // matter most; at least one pixel per step.
            float t = (float(j) + step_noise) / float(steps);
            float offset = max(t * t * r_px, float(j) + 1.0);
            for (int side = 0; side < 2; ++side) {
                float sgn = side == 0 ? 1.0 : -1.0;
                vec2 uv = (vec2(pixel) + 0.5 + dir_px * (offset * sgn)) / vec2(pc.size);
                // Off screen there is no horizon information: skipped, so
                // nothing pops as samples leave the screen.
                AoSurface q = ao_surface_at(uv);
                vec3 point;
                if (!q.valid || !ao_plane_point(q, uv, point)) {
                    continue; // off screen, background or edge-on
                }
                vec3 delta = point - p;
                float dist = length(delta);
                if (dist < 1e-6) {
                    continue;
                }
                float c = dot(delta, v) / dist;
                float weight = clamp((pc.radius - dist) / (0.1 * pc.radius), 0.0, 1.0);
                if (side == 0) {
                    cos_pos = max(cos_pos, mix(low_pos, c, weight));
                } else {
                    cos_neg = max(cos_neg, mix(low_neg, c, weight));
                }
            }
        }
        float h_pos = acos(clamp(cos_pos, -1.0, 1.0));
        float h_neg = -acos(clamp(cos_neg, -1.0, 1.0));
        h_pos = n_angle + min(h_pos - n_angle, HALF_PI);
        h_neg = n_angle + max(h_neg - n_angle, -HALF_PI);
        float sin_n = sin(n_angle);
        float arc_pos = 0.25 * (cos_n + 2.0 * h_pos * sin_n - cos(2.0 * h_pos - n_angle));
        float arc_neg = 0.25 * (cos_n + 2.0 * h_neg * sin_n - cos(2.0 * h_neg - n_angle));
        float local = proj_len * (arc_pos + arc_neg);
        visibility += local;
        // What the slice would see unoccluded (h = n -+ pi/2).
        open_sum += proj_len * (cos_n + n_angle * sin_n);
        // The middle of the visible arc, weighted by what the slice sees.
        float mid = 0.5 * (h_pos + h_neg);
        bent_sum += (v * cos(mid) + ortho * sin(mid)) * local;
    }
    bent = dot(bent_sum, bent_sum) > 1e-10 ? normalize(bent_sum) : n;
    return clamp(visibility / max(open_sum, 1e-6), 0.0, 1.0);
}
#endif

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
    vec3 p = ao_view_position((vec2(pixel) + 0.5) / vec2(pc.size), surface.w);
    vec3 n = ao_view_normal(surface.xyz);
    vec3 bent = n;
    float visibility = 1.0;
#if defined(AO_HEMISPHERE)
    visibility = hemisphere(p, n, pixel, bent);
#elif defined(AO_DISC)
    visibility = disc(p, n, pixel);
#elif defined(AO_HORIZON)
    visibility = horizon(p, n, pixel, bent);
#endif
#if AO_BENT_NORMAL
    vec3 bent_world = normalize(ao_world_direction(bent));
    imageStore(out_ao, pixel, vec4(visibility, ao_encode_direction(bent_world)));
#else
    imageStore(out_ao, pixel, vec4(visibility));
#endif
}
