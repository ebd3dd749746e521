// Screen-space shadow resolve: reconstructs each visible pixel's world
// position from the depth buffer, projects it into its light's atlas tile
// and filters the depth comparison. Writes one visibility per light into a
// mask of RGBA8 layers (light i: layer i / 4, channel i % 4) that the
// lighting pass reads, or (OUTPUT_DIRECT) the shadowed direct light itself.
//
// Variants (defines, see shadow/settings.rs):
//   FILTER_MODE  0 hard, 1 hw2x2, 2 grid, 3 poisson, 4 jittered, 5 pcss,
//                6 filterable map (MOMENT_KIND, MOMENT_BITS: common/moments.glsl),
//                7 ray traced: RAYS rays per light through the scene's
//                acceleration structure (binding 13, ray queries; see
//                traced_light), no map
//   HYBRID_RAYS  > 0 with pcss: where the map cannot decide (map_unsure: a
//                penumbra; a caster found where a map texel covers more
//                than HYBRID_FOOTPRINT pixels; with contact shadows a march
//                that hits where the map sees light),
//                HYBRID_RAYS rays are traced instead (see light_shadow);
//                the counters then hold traced and all lookups
//   DEFER_TRACING 1 (hybrid, mask output): the lookups to trace are listed
//                (binding 19, counted at 20) instead of traced in place,
//                so that one traced lane does not hold up its SIMD row;
//                a full list traces in place
//   DEFERRED_STAGE 1: the dispatch (binding 21) of stage 2 from the list's
//                length; 2: traces the listed lookups into the mask, 64
//                per workgroup
//   TAPS         filter taps (poisson, jittered, pcss); GRID_SIZE for grid
//   BLOCKER_TAPS pcss blocker-search taps
//   ADAPTIVE     1: poisson: four probe taps first, the full kernel only where
//                they disagree; pcss: four blocker probes decide unanimous lit
//                and umbra regions per subgroup (see pcss)
//   SUBGROUP_COUNTING 1: adaptive tallies summed per subgroup (no barrier)
//   SUBGROUP_VOTE 1: adaptive PCSS decides unanimous lit and umbra regions
//                per subgroup (see pcss); without votes it runs the full kernels
//   FLOOR        1: the benchmark's floor, the same reads and writes, no lookup
//   BIAS_MODE    0 constant, 1 slope-scaled (hardware), 2 normal offset,
//                3 receiver plane, 4 automatic
//   LIGHT_LISTS  1: only the lights in the pixel's tiled light list are
//                looked up (light_lists.glsl); the others cannot reach it
//                and read 1
//   CONTACT_STEPS samples of the screen-space contact-shadow march toward
//                each light (0: none; see contact_march and with_contact)
//   OUTPUT_DIRECT 1: no mask; each pixel sums its lights' irradiance times
//                their visibility (lighting.glsl's direct term without the
//                albedo) into one RGBA16F image, looking up only the lights
//                that reach it (attenuation and n.l above zero);
//                2: the same sum, shaded into the frame's HDR radiance
//                (common/shading.glsl with the base colour, binding 22,
//                the environment's SH, 24, and with HAS_AO the ambient
//                visibility, 23): the lighting pass is then not needed
// Everything runs in a compute shader: there are no screen-space
// derivatives, so no seams at cascade boundaries; the receiver plane comes
// from the G-buffer normal instead.
#version 460
#ifdef SUBGROUP_COUNTING
#if SUBGROUP_COUNTING
#extension GL_KHR_shader_subgroup_basic : require
#extension GL_KHR_shader_subgroup_arithmetic : require
#endif
#endif
#ifdef SUBGROUP_VOTE
#if SUBGROUP_VOTE
#extension GL_KHR_shader_subgroup_vote : require
#endif
#endif
#ifndef FILTER_MODE
#define FILTER_MODE 0
#endif
#ifndef HYBRID_RAYS
#define HYBRID_RAYS 0
#endif
// Whether the variant traces rays, and with how many per lookup.
#define TRACES_RAYS (FILTER_MODE == 7 || HYBRID_RAYS > 0)
#if HYBRID_RAYS > 0
#define RAYS HYBRID_RAYS
// Screen pixels per map texel beyond which the hybrid traces wherever the
// blocker search found a caster (see light_shadow).
const float HYBRID_FOOTPRINT = 4.0;
#endif
#if TRACES_RAYS
#extension GL_EXT_ray_query : require
#extension GL_EXT_nonuniform_qualifier : require
#endif
#include "common/frame.glsl"
#include "common/shadows.glsl"
#include "common/lights.glsl"
#include "common/moments.glsl"
#include "common/sampling.glsl"

#ifndef DEFER_TRACING
#define DEFER_TRACING 0
#endif
#ifndef DEFERRED_STAGE
#define DEFERRED_STAGE 0
#endif
#if DEFERRED_STAGE == 1
layout(local_size_x = 1) in;
#elif DEFERRED_STAGE == 2
layout(local_size_x = 64) in;
#else
layout(local_size_x = 8, local_size_y = 8) in;
#endif

layout(set = 0, binding = 0) uniform Frame { FrameData frame; };
layout(set = 0, binding = 1) readonly buffer Views { ShadowView views[]; };
layout(set = 0, binding = 2) readonly buffer Lights { ShadowLight shadow_lights[]; };
layout(set = 0, binding = 3) uniform sampler2D gbuffer_depth;
layout(set = 0, binding = 4) uniform sampler2D gbuffer_normal;
layout(set = 0, binding = 5) uniform sampler2DShadow atlas_compare;
layout(set = 0, binding = 6) uniform sampler2D atlas_depth;
#ifndef OUTPUT_DIRECT
#define OUTPUT_DIRECT 0
#endif
#ifndef TRACED_OUTPUT
#define TRACED_OUTPUT 0
#endif
#if TRACED_OUTPUT
// The hybrid's classification, laid out like the mask: 1 where traced.
layout(set = 0, binding = 14, rgba8) uniform writeonly image2DArray traced_mask;
#endif
#if OUTPUT_DIRECT
layout(set = 0, binding = 7, rgba16f) uniform writeonly image2D direct_light;
layout(set = 0, binding = 11) readonly buffer FrameLights { GpuLight lights[]; };
#endif
#if OUTPUT_DIRECT == 2
layout(set = 0, binding = 22) uniform sampler2D gbuffer_base_color;
#ifdef HAS_AO
layout(set = 0, binding = 23) uniform sampler2D ambient_visibility;
#endif
layout(set = 0, binding = 24) readonly buffer Sky { vec4 sky_sh[9]; };
#endif
#if !OUTPUT_DIRECT
#if DEFERRED_STAGE == 2
layout(set = 0, binding = 7, rgba8) uniform image2DArray shadow_mask;
#else
layout(set = 0, binding = 7, rgba8) uniform writeonly image2DArray shadow_mask;
#endif
#endif
layout(set = 0, binding = 8) readonly buffer Poisson { vec2 poisson[]; };
#if FILTER_MODE == 6
layout(set = 0, binding = 12) uniform sampler2D moment_atlas;
#endif
#if TRACES_RAYS
#include "common/ray_queries.glsl"
#endif
#if DEFER_TRACING || DEFERRED_STAGE > 0
// The lookups left to trace: per item the pixel (x | y << 16) and its mask
// layer with the bits of its lights to trace (layer | bits << 16); at most
// one item per pixel of the viewport (trace_capacity).
layout(set = 0, binding = 19) buffer TraceList { uvec2 trace_items[]; };
layout(set = 0, binding = 20) buffer TraceCount { uint trace_count; };
uint trace_capacity() {
    return uint(frame.viewport.x) * uint(frame.viewport.y);
}
#endif
#if DEFERRED_STAGE == 1
layout(set = 0, binding = 21) writeonly buffer TraceDispatch { uint trace_groups[4]; };
#endif
layout(set = 0, binding = 9) buffer Counters { uint full_kernel; uint evaluations; } counters;
#ifndef LIGHT_LISTS
#define LIGHT_LISTS 0
#endif
#if LIGHT_LISTS
#define LIGHT_LISTS_BINDING 10
#endif
#include "common/light_lists.glsl"

layout(push_constant) uniform Push {
    uint light_count;
    uint layer_count;
    float atlas_size;
    float filter_radius; // texels, for poisson / jittered / adaptive
    float contact_length; // meters, the contact-shadow march
    float contact_thickness; // meters, how thick visible surfaces are assumed
    vec2 moment_exponents; // EVSM warps (filterable maps)
    float bleed_reduction; // filterable maps' light-bleeding reduction
    float ray_offset; // ray-traced: how far off the surface rays start (m)
    uint shading_flags; // OUTPUT_DIRECT 2: lighting.glsl's flags
    float sky_intensity; // OUTPUT_DIRECT 2: the environment's scale
} pc;
#if OUTPUT_DIRECT == 2
#include "common/shading.glsl"
#endif

#define BIAS_CONSTANT 0
#define BIAS_SLOPE 1
#define BIAS_NORMAL_OFFSET 2
#define BIAS_RECEIVER_PLANE 3
#define BIAS_AUTO 4
#ifndef BIAS_MODE
#define BIAS_MODE BIAS_AUTO
#endif
#ifndef TAPS
#define TAPS 16
#endif
#ifndef GRID_SIZE
#define GRID_SIZE 3
#endif
#ifndef BLOCKER_TAPS
#define BLOCKER_TAPS 16
#endif
#ifndef ADAPTIVE
#define ADAPTIVE 0
#endif
#ifndef SUBGROUP_COUNTING
#define SUBGROUP_COUNTING 0
#endif
#ifndef SUBGROUP_VOTE
#define SUBGROUP_VOTE 0
#endif
#ifndef FLOOR
#define FLOOR 0
#endif
#ifndef CONTACT_STEPS
#define CONTACT_STEPS 0
#endif
// Widest PCSS kernel, in texels: bounds the cost and keeps taps in the tile
// (set from shadow/resolve.rs, which widens cube faces by it).
#ifndef MAX_KERNEL_TEXELS
#define MAX_KERNEL_TEXELS 24.0
#endif

// Whether lookups are counted: adaptive filters count those that took the
// full kernel, the hybrid those it traced.
#define COUNTING (ADAPTIVE || HYBRID_RAYS > 0)
#if COUNTING && !SUBGROUP_COUNTING
shared uint group_full;
shared uint group_evaluations;
#endif
// Per-invocation tallies, added to the group's once at the end.
uint invocation_full = 0u;
uint invocation_evaluations = 0u;

// Hard compares with contact shadows: the distance toward the light of the
// occluder the map found for the current light (1e30: none), the nearest
// over the views looked up (shadow_visibility sets it, light_shadow resets it).
float map_blocker = 1e30;
// Set by a lookup the map cannot decide (pcss: a visibility strictly
// between 0 and 1, a penumbra): the hybrid traces there.
bool map_unsure = false;
// World size of the last lookup's map texel at the receiver, and whether
// its PCSS blocker search found a blocker (the hybrid's footprint test).
float map_texel = 0.0;
bool map_found_blocker = false;
// Whether the latest light_shadow traced (the hybrid), for TRACED_OUTPUT.
bool lookup_traced = false;

// Where the lookup happens: atlas uv and depth of the receiver, the depth
// slope of its plane per atlas uv (receiver-plane bias), the clamp window
// and the bias.
struct Lookup {
    vec2 uv;
    float z;
    vec2 gradient;
    vec4 window; // xy min, zw max uv for tap centres
    float bias;
};

// Interleaved gradient noise: a per-pixel rotation that averages out over
// neighbouring pixels.
float ign(vec2 pixel) {
    return fract(52.9829189 * fract(dot(pixel, vec2(0.06711056, 0.00583715))));
}

// The same noise moved along the golden-ratio sequence by the frame's
// index in the shadow history (frame.counts.z, 0 without accumulation, so
// that the plain patterns are unchanged): accumulated frames see rotations
// that stay stratified in time.
float pattern_noise(vec2 pixel) {
    return fract(ign(pixel) + 0.6180339887 * float(frame.counts.z));
}

uint hash(uint x) {
    x ^= x >> 16; x *= 0x7feb352du; x ^= x >> 15; x *= 0x846ca68bu; x ^= x >> 16;
    return x;
}

// One tap at `offset` texels from the lookup centre: hardware 2x2
// comparison for the filtered variants, one nearest compare for `hard`.
float tap(Lookup k, vec2 offset, bool bilinear) {
    vec2 d = offset / pc.atlas_size;
    vec2 uv = clamp(k.uv + d, k.window.xy, k.window.zw);
    float reference = k.z + dot(k.gradient, uv - k.uv) - k.bias;
    if (bilinear) {
        return texture(atlas_compare, vec3(uv, reference));
    }
    float stored = texelFetch(atlas_depth, ivec2(uv * pc.atlas_size), 0).r;
    return reference <= stored ? 1.0 : 0.0;
}

mat2 rotation(float angle) {
    float c = cos(angle), s = sin(angle);
    return mat2(c, s, -s, c);
}

// Kernel of `count` rotated Poisson taps of radius `radius` texels,
// starting at tap `first` (adaptive probes are the first four).
float poisson_taps(Lookup k, float radius, uint first, uint count, mat2 rot) {
    float sum = 0.0;
    for (uint i = first; i < first + count; ++i) {
        sum += tap(k, rot * poisson[i] * radius, true);
    }
    return sum;
}

float jittered_taps(Lookup k, float radius, uvec2 pixel) {
    const int side = int(sqrt(float(TAPS)) + 0.5);
    float sum = 0.0;
    uint seed = hash(pixel.x * 1973u + pixel.y * 9277u + frame.counts.z * 26699u);
    for (int y = 0; y < side; ++y) {
        for (int x = 0; x < side; ++x) {
            seed = hash(seed);
            vec2 jitter = vec2(seed & 0xffffu, seed >> 16) / 65535.0;
            vec2 cell = (vec2(x, y) + jitter) / float(side) * 2.0 - 1.0;
            sum += tap(k, cell * radius, true);
        }
    }
    return sum / float(side * side);
}

// PCF with an adaptive early-out: four probe taps first; where they agree
// (fully lit or fully shadowed) the kernel is skipped.
float filtered(Lookup k, float radius, mat2 rot, inout bool full) {
#if ADAPTIVE
    float probes = poisson_taps(k, radius, 0u, 4u, rot);
    if (probes == 0.0 || probes == 4.0) {
        return probes * 0.25;
    }
    full = true;
    return (probes + poisson_taps(k, radius, 4u, uint(TAPS) - 4u, rot)) / float(TAPS);
#else
    full = true;
    return poisson_taps(k, radius, 0u, uint(TAPS), rot) / float(TAPS);
#endif
}

// Linear distance from the light of a stored depth in view v.
float linear_depth(vec4 params, float z) {
    float near = params.z, far = params.w;
    if (params.y > 0.5) {
        return near + z * (far - near);
    }
    return near * far / (far - z * (far - near));
}

// Blocker tap `i` of the PCSS search (radius `search` texels), added to
// `count` and `depth_sum` (linear light distance).
void blocker_tap(Lookup k, vec4 params, float search, mat2 rot, uint i,
                 inout float count, inout float depth_sum) {
    vec2 uv = clamp(k.uv + rot * poisson[i] * search / pc.atlas_size, k.window.xy, k.window.zw);
    float stored = texelFetch(atlas_depth, ivec2(uv * pc.atlas_size), 0).r;
    float reference = k.z + dot(k.gradient, uv - k.uv) - k.bias;
    if (stored < reference) {
        count += 1.0;
        depth_sum += linear_depth(params, stored);
    }
}

// The blocker taps adaptive PCSS probes first: of the first sixteen Poisson
// points, four at radii 0.17 to 0.99 a quarter turn apart, so that with
// each lane's own rotation a subgroup's probes cover the whole disc.
bool is_blocker_probe(uint i) {
    return i == 15u || i == 7u || i == 10u || i == 4u;
}

// Widest PCSS kernel in view vi: a cube face's guard band may be narrower
// than MAX_KERNEL_TEXELS (small tiles), and a wider kernel would leave it.
float pcss_max_kernel(uint vi) {
    return max(min(MAX_KERNEL_TEXELS, views[vi].tile.w), 1.0);
}

// PCSS filter radius in texels for an average blocker distance, at most
// `max_kernel`. There is no minimum: a penumbra narrower than a texel (the
// real sun's, 0.27 degrees) shrinks the taps together until, at 0, they are
// one hardware 2x2 compare; a one-texel floor drew such penumbrae some ten
// times too wide (issue 16).
float penumbra_radius(vec4 params, float source, float d_receiver, float d_blocker, float max_kernel) {
    float radius;
    if (params.y > 0.5) {
        radius = (d_receiver - d_blocker) * tan(source) / params.x;
    } else {
        radius = source * (d_receiver - d_blocker) / (d_blocker * params.x * d_receiver);
    }
    return clamp(radius, 0.0, max_kernel);
}

// Percentage-closer soft shadows: blocker search over the region the
// light's source can be seen through, penumbra width from the receiver and
// the average blocker distance, then PCF with that radius (clamped).
//
// Adaptive (with subgroup votes): four of the blocker taps are probes,
// and the subgroup decides together, since its lanes pay for its longest
// path anyway: where no active lane's probes found a blocker the region is
// lit; where every lane's probes all hit and so do four filter probes at
// the radius they give, it is umbra. Anywhere else each lane continues
// with exactly the full kernels, so only unanimous regions can differ.
// Votes count the lanes active here; a lane always votes with its own
// probes, so with fewer active lanes it decides from fewer probes (at
// worst its own four), never from none.
float pcss(Lookup k, uint vi, uint li, mat2 rot, inout bool full) {
    vec4 params = views[vi].params;
    float source = shadow_lights[li].position.w;  // meters (local) or radians (sun)
    float d_receiver = linear_depth(params, k.z);
    float max_kernel = pcss_max_kernel(vi);
    // Search radius in texels: where an occluder between the source's edge
    // and the receiver can project. The nearest caster bounds it: the cone
    // from the receiver to the source is widest there, and nothing lies
    // nearer (the near plane alone made the sun's search the widest kernel
    // everywhere, its 16 taps spread over blockers that cannot matter).
    float nearest = max(views[vi].light_axis.w, params.z);
    float search;
    if (params.y > 0.5) {
        search = (d_receiver - nearest) * tan(source) / params.x;
    } else {
        search = source * (d_receiver - nearest) / (d_receiver * nearest * params.x);
    }
    search = clamp(search, 1.0, max_kernel);
    float blockers = 0.0, blocker_depth = 0.0;
#if ADAPTIVE && SUBGROUP_VOTE
    for (uint i = 0u; i < uint(BLOCKER_TAPS); ++i) {
        if (is_blocker_probe(i)) {
            blocker_tap(k, params, search, rot, i, blockers, blocker_depth);
        }
    }
    if (!subgroupAny(blockers > 0.0)) {
        return 1.0;
    }
    if (subgroupAll(blockers == 4.0)) {
        float radius = penumbra_radius(params, source, d_receiver, blocker_depth / blockers, max_kernel);
        float lit_probes = poisson_taps(k, radius, 0u, 4u, rot);
        if (subgroupAll(lit_probes == 0.0)) {
            return 0.0;
        }
    }
    full = true;
    for (uint i = 0u; i < uint(BLOCKER_TAPS); ++i) {
        if (!is_blocker_probe(i)) {
            blocker_tap(k, params, search, rot, i, blockers, blocker_depth);
        }
    }
#else
    full = true;
    for (uint i = 0u; i < uint(BLOCKER_TAPS); ++i) {
        blocker_tap(k, params, search, rot, i, blockers, blocker_depth);
    }
#endif
    if (blockers == 0.0) {
        return 1.0;
    }
    map_found_blocker = true;
    float radius = penumbra_radius(params, source, d_receiver, blocker_depth / blockers, max_kernel);
    float vis = poisson_taps(k, radius, 0u, uint(TAPS), rot) / float(TAPS);
    // Tracing also where only some blockers were found (the search region
    // is wider than the penumbra) traced 2-3x as many lookups for a
    // quarter less error on bench and crevices (issue 21's note).
    map_unsure = map_unsure || (vis > 0.0 && vis < 1.0);
    return vis;
}

#if FILTER_MODE == 6
// A filterable map's visibility: one bilinear lookup of the prefiltered
// moments around the receiver, bounded at its depth less the bias.
float filterable_visibility(Lookup k, vec4 params) {
    vec2 uv = clamp(k.uv, k.window.xy, k.window.zw);
    vec4 m = textureLod(moment_atlas, uv, 0.0);
    float d = moment_depth(params, k.z - k.bias);
    return reduce_bleeding(moment_visibility(m, d, pc.moment_exponents, min_variance(params)), pc.bleed_reduction);
}
#endif

// Visibility of light `li` through view `vi` at world point p with normal n.
float shadow_visibility(uint vi, uint li, vec3 p, vec3 n, vec3 l, vec2 pixel) {
    // Outside the view's frustum the light does not reach p (beyond a spot's
    // cone or range): nothing to test.
    mat4 view_proj = views[vi].view_proj;
    vec4 clip = view_proj * vec4(p, 1.0);
    if (clip.w <= 0.0 || any(greaterThan(abs(clip.xy), vec2(clip.w))) || clip.z > clip.w) {
        return 1.0;
    }
    // Surfaces facing away from the light shadow themselves.
    if (dot(n, l) <= 0.0) {
        return 0.0;
    }
    vec4 params = views[vi].params;
    vec4 light_params = shadow_lights[li].params;
    vec3 light_position = shadow_lights[li].position.xyz;
    vec3 axis = views[vi].light_axis.xyz;
    float n_dot_l = clamp(dot(n, l), 0.0, 1.0);
    float sin_theta = sqrt(max(1.0 - n_dot_l * n_dot_l, 0.0));
    float tan_theta = min(sin_theta / max(n_dot_l, 1e-3), 10.0);
    // World size of one texel at p: constant for orthographic views,
    // proportional to the distance along the axis for perspective ones.
    float texel = params.x;
    float depth_scale = 1.0; // world units -> stored depth units (orthographic)
    float dist = max(dot(p - light_position, axis), params.z);
    if (params.y < 0.5) {
        texel *= dist;
    } else {
        depth_scale = 1.0 / (params.w - params.z);
    }
    map_texel = max(map_texel, texel);
    vec3 offset_p = p;
    float world_bias = 0.0;
    float bias = 0.0;
    bool plane = false;
#if BIAS_MODE == BIAS_CONSTANT
    bias = light_params.z;
#elif BIAS_MODE == BIAS_SLOPE
    bias = 0.0; // the hardware slope-scaled bias was applied when rendering depth
#elif BIAS_MODE == BIAS_NORMAL_OFFSET
    offset_p = p + n * (light_params.y * texel);
#elif BIAS_MODE == BIAS_RECEIVER_PLANE
    // Compare against the receiver's plane at each tap's texel: exact for
    // planar receivers; a tenth of a texel of slack for rounding.
    plane = true;
    world_bias = texel * 0.1 * (1.0 + tan_theta);
#elif FILTER_MODE == 0
    // Automatic, hard compares: the receiver's plane at the texel's centre
    // removes the depth slope exactly on planes at every angle, so only a
    // tenth of a texel of slack is left. A normal offset covers what the
    // plane cannot, concave creases and curvature, but its sideways part
    // moves the shadow on the receiver by
    // offset * sin / cos: a full texel moved a box's shadow 0.85 texels
    // toward a 20-degree sun and lit facades under a 12-degree one (issue
    // 16). Scaled by cos it is at most half a texel (at 45 degrees) and
    // vanishes at grazing light. The price: faces smaller than a texel seen
    // at grazing light (a kerb's side under a lamp) lose their protection
    // and a few of their pixels shadow themselves.
    offset_p = p + n * (light_params.y * texel * sin_theta * n_dot_l);
    world_bias = texel * 0.1 * (1.0 + tan_theta);
    plane = true;
#else
    // Automatic, filtered: offset along the normal where the receiver is
    // steep to the light (sin; at most half a texel beyond 60 degrees, for
    // the sideways shift above) plus half a texel of depth slope (tan),
    // both from the texel's world size, so it holds at every light angle;
    // the receiver plane tilts wide kernels. Their taps reach neighbouring
    // texels the plane only approximates, so they keep the larger slack
    // and more of the offset than hard compares.
    offset_p = p + n * (light_params.y * texel * sin_theta * max(n_dot_l, 0.5));
    world_bias = texel * (0.5 * tan_theta + 0.1);
    // Filterable maps read one bilinear moment lookup: no plane to tilt.
    plane = FILTER_MODE >= 2 && FILTER_MODE != 6;
#endif
    vec4 offset_clip = view_proj * vec4(offset_p, 1.0);
    vec3 ndc = offset_clip.xyz / offset_clip.w;
    vec4 rect = views[vi].atlas_rect;
    Lookup k;
    k.uv = rect.xy + (ndc.xy * 0.5 + 0.5) * rect.zw;
    k.z = ndc.z;
    if (k.z >= 1.0) {
        return 1.0; // beyond the far plane: nothing can occlude
    }
    if (world_bias > 0.0) {
        if (params.y > 0.5) {
            bias = world_bias * depth_scale;
        } else {
            // Perspective depth: d(ndc z)/d(dist) = near*far / ((far-near) * dist^2).
            float near = params.z, far = params.w;
            bias = world_bias * near * far / ((far - near) * dist * dist);
        }
    }
    k.gradient = vec2(0.0);
    if (plane) {
        // Depth slope of the receiver's plane per atlas uv, from two tangent
        // points projected like p.
        vec3 t1 = normalize(abs(n.y) < 0.9 ? cross(n, vec3(0.0, 1.0, 0.0)) : cross(n, vec3(1.0, 0.0, 0.0)));
        vec3 t2 = cross(n, t1);
        vec4 c1 = view_proj * vec4(offset_p + t1 * texel, 1.0);
        vec4 c2 = view_proj * vec4(offset_p + t2 * texel, 1.0);
        vec3 d1 = vec3((c1.xy / c1.w * 0.5 + 0.5) * rect.zw + rect.xy - k.uv, c1.z / c1.w - k.z);
        vec3 d2 = vec3((c2.xy / c2.w * 0.5 + 0.5) * rect.zw + rect.xy - k.uv, c2.z / c2.w - k.z);
        float det = d1.x * d2.y - d2.x * d1.y;
        if (abs(det) > 1e-14) {
            k.gradient = vec2(d1.z * d2.y - d2.z * d1.y, d2.z * d1.x - d1.z * d2.x) / det;
        }
#if FILTER_MODE == 0
        // Hard compares read one texel: use the plane at that texel's centre
        // where it lies nearer the light than the receiver. Where it lies
        // farther, the receiver's own depth: a planar receiver's stored depth
        // there is farther still (no acne), and anything stored between the
        // two is behind the receiver, so it cannot shadow it. Extending the
        // plane there shadowed receivers beside a concave crease through the
        // other face's texels (a box's lit base, a wall's foot; issue 16).
        vec2 centre = (floor(k.uv * pc.atlas_size) + 0.5) / pc.atlas_size;
        k.z += min(dot(k.gradient, centre - k.uv), 0.0);
        k.uv = centre;
        k.gradient = vec2(0.0);
#endif
    }
    // Tap centres stay a kernel radius (plus half a texel) inside the tile,
    // except in cube faces widened by at least that reach beyond the
    // directions they own (tile.z texels): their taps may use the whole
    // tile, and clamping them a reach inside would move a face edge's taps
    // onto other surfaces and find false blockers there.
#if FILTER_MODE == 5
    float reach = pcss_max_kernel(vi) + 1.5;
#elif FILTER_MODE == 2
    float reach = float(GRID_SIZE / 2) + 1.5;
#elif FILTER_MODE == 3 || FILTER_MODE == 4
    float reach = pc.filter_radius + 1.5;
#else
    float reach = 1.5;
#endif
    float inset_texels = views[vi].tile.z >= reach ? 1.5 : min(reach, 0.25 * views[vi].tile.x);
    vec2 inset = vec2(inset_texels / pc.atlas_size);
    k.window = vec4(rect.xy + inset, rect.xy + rect.zw - inset);
    k.bias = bias;
    mat2 rot = rotation(6.2831853 * pattern_noise(pixel));
    bool full = false;
    float vis;
#if FILTER_MODE == 0
    vis = tap(k, vec2(0.0), false);
#if CONTACT_STEPS > 0
    if (vis < 0.5) {
        // How far toward the light the occluder lies, for the march (with_contact).
        float stored = texelFetch(atlas_depth, ivec2(k.uv * pc.atlas_size), 0).r;
        float along_axis = params.y > 0.5 ? 1.0 : max(dot(l, -axis), 1e-3);
        float blocker = (linear_depth(params, k.z) - linear_depth(params, stored)) / along_axis;
        map_blocker = min(map_blocker, blocker);
    }
#endif
#elif FILTER_MODE == 1
    vis = tap(k, vec2(0.0), true);
#elif FILTER_MODE == 2
    float sum = 0.0;
    for (int y = 0; y < GRID_SIZE; ++y) {
        for (int x = 0; x < GRID_SIZE; ++x) {
            sum += tap(k, vec2(x, y) - float(GRID_SIZE / 2), true);
        }
    }
    vis = sum / float(GRID_SIZE * GRID_SIZE);
#elif FILTER_MODE == 3
    vis = filtered(k, pc.filter_radius, rot, full);
#elif FILTER_MODE == 4
    vis = jittered_taps(k, pc.filter_radius, uvec2(pixel));
#elif FILTER_MODE == 5
    vis = pcss(k, vi, li, rot, full);
#elif FILTER_MODE == 6
    vis = filterable_visibility(k, params);
#endif
#if ADAPTIVE
    invocation_evaluations += 1u;
    invocation_full += full ? 1u : 0u;
#endif
    return vis;
}

// What a contact-shadow march found (contact_march).
const int MARCH_UNKNOWN = 0; // nothing hid the light, but not every sample was seen free
const int MARCH_HIT = 1;     // a visible surface hides the light
const int MARCH_CLEAR = 2;   // every sample is visible to the camera: free space

// Screen-space contact shadow: marches from surface point p (normal n)
// along unit direction l toward the light through the depth buffer for
// pc.contact_length meters (at most `reach`, the distance to a local
// light). A sample is hidden where the visible surface at its pixel is
// nearer the camera than it, by less than pc.contact_thickness, and lies
// off the receiver's own tangent plane (so a plane never shadows itself,
// whatever the viewing angle): MARCH_HIT. A sample no farther from the
// camera than the visible surface at its pixel is itself visible, so no
// surface is there; when every sample is, the march is MARCH_CLEAR. The
// march is linear in clip space and view depth, so a step costs one normal
// fetch; the samples are offset per pixel by noise so that they cover the
// march between pixels.
int contact_march(vec3 p, vec3 n, vec3 l, float len, vec2 pixel) {
    vec4 clip_p = frame.view_proj * vec4(p, 1.0);
    vec4 clip_l = frame.view_proj * vec4(l, 0.0);
    float depth_p = -(frame.view * vec4(p, 1.0)).z;
    float depth_l = -(frame.view * vec4(l, 0.0)).z;
    float jitter = pattern_noise(pixel + vec2(37.0, 11.0));
    bool free = true;
    for (int i = 0; i < CONTACT_STEPS; ++i) {
        float t = len * (float(i) + jitter) / float(CONTACT_STEPS);
        vec4 clip = clip_p + clip_l * t;
        if (clip.w <= 0.0) {
            return MARCH_UNKNOWN;
        }
        vec2 uv = clip.xy / clip.w * 0.5 + 0.5;
        if (any(lessThan(uv, vec2(0.0))) || any(greaterThanEqual(uv, vec2(1.0)))) {
            return MARCH_UNKNOWN; // off screen: nothing known
        }
        ivec2 at = ivec2(uv * frame.viewport.xy);
        float visible = -texelFetch(gbuffer_normal, at, 0).w; // 0 where no surface
        float behind = depth_p + depth_l * t - visible;
        // Rounding and a hundredth of the way marched.
        float tolerance = 1e-4 * depth_p + 0.01 * t;
        if (visible <= 0.0 || behind <= tolerance) {
            continue; // the sample is seen: free space
        }
        float d = texelFetch(gbuffer_depth, at, 0).r;
        vec3 s = world_from_depth(frame.inv_view_proj, (vec2(at) + 0.5) * frame.viewport.zw, d);
        bool own_plane = dot(s - p, n) <= tolerance;
        if (!own_plane && behind < pc.contact_thickness) {
            return MARCH_HIT;
        }
        // Behind the receiver's own plane (rounding at grazing views) the
        // sample is free; behind anything thicker, unknown.
        free = free && own_plane;
    }
    return free ? MARCH_CLEAR : MARCH_UNKNOWN;
}

// A map's visibility `vis` combined with the contact shadow toward the
// light: a march that hits shadows the pixel. For hard compares the march
// also overrules the map where the map's occluder lies within the march
// and the march saw every sample free: the occluder is not there (beside
// concave creases the map's texel holds the other face's depth, which
// shadowed lit receivers; issue 20).
float with_contact(float vis, vec3 p, vec3 n, vec3 l, float reach, vec2 pixel) {
#if CONTACT_STEPS > 0
    // Facing away, the light adds nothing: no march.
    if (dot(n, l) <= 0.0) {
        return vis;
    }
    float len = min(pc.contact_length, reach);
    // The samples certainly cover this much of the march, whatever the jitter.
    bool blocker_in_reach = FILTER_MODE == 0 && map_blocker < len * float(CONTACT_STEPS - 1) / float(CONTACT_STEPS);
    if (vis > 0.0 || blocker_in_reach) {
        int march = contact_march(p, n, l, len, pixel);
#if HYBRID_RAYS > 0
        // The hybrid's contacts: where the map sees light and the march an
        // occluder (one the bias detached from its shadow, or a thin one the
        // depth buffer thickens), rays decide.
        if (march == MARCH_HIT && vis > 0.0) {
            map_unsure = true;
            return vis;
        }
#endif
        if (march == MARCH_HIT) {
            return 0.0;
        }
        if (march == MARCH_CLEAR && blocker_in_reach) {
            return 1.0;
        }
    }
#endif
    return vis;
}

#if TRACES_RAYS
#ifndef RAYS
#define RAYS 1
#endif

// Whether the light reaches `origin` along d (unit) within t_max, from the
// surface's front side (below the tangent plane, normal n, the surface
// itself blocks): 1 or 0.
float ray_open(vec3 origin, vec3 n, vec3 d, float t_max) {
    return dot(n, d) > 0.0 && !ray_blocked(origin, d, t_max) ? 1.0 : 0.0;
}

// Visibility of light `index` at p, traced: what the reference computes
// (tools/reference). With one ray (or a light without size) the hard
// shadow: one ray toward the light's centre, unbounded for the sun, up to
// the light for spot and point lights. With RAYS rays, the soft one: the
// fraction of rays that reach points spread over the light's source, the
// disc of its radius facing p (spot, point) or the cone of directions of
// its angular radius (the sun), in a Hammersley set shifted per pixel and
// per frame. Beyond a spot's cone there is nothing to shadow: 1.
float traced_light(uint index, uint kind, vec3 p, vec3 n, vec2 pixel) {
    uint first = shadow_lights[index].info.x;
    float radius = shadow_lights[index].position.w;
    // Off the surface along its normal by the reference's epsilon (a
    // fraction of the scene's size, pc.ray_offset), far beyond the
    // rounding of the position rebuilt from depth.
    vec3 origin = p + n * pc.ray_offset;
    vec3 light_position = shadow_lights[index].position.xyz;
    bool directional = kind == SHADOW_DIRECTIONAL;
    if (kind == SHADOW_SPOT) {
        vec4 clip = views[first].view_proj * vec4(p, 1.0);
        if (clip.w <= 0.0 || any(greaterThan(abs(clip.xy), vec2(clip.w)))) {
            return 1.0;
        }
    }
    vec3 centre = directional ? -views[first].light_axis.xyz : normalize(light_position - origin);
    const float UNBOUNDED = 1e30;
    if (RAYS == 1 || radius <= 0.0) {
        float t_max = directional ? UNBOUNDED : length(light_position - origin) - pc.ray_offset;
        return ray_open(origin, n, centre, t_max);
    }
    vec3 t, b;
    orthonormal_basis(centre, t, b);
    vec2 shift = vec2(pattern_noise(pixel), pattern_noise(pixel + vec2(17.0, 59.0)));
    float cos_max = cos(min(radius, 1.5));
    float open = 0.0;
    for (uint i = 0u; i < uint(RAYS); ++i) {
        vec2 u = fract(vec2((float(i) + 0.5) / float(RAYS), radical_inverse(i)) + shift);
        float phi = 6.28318530718 * u.y;
        vec2 around = vec2(cos(phi), sin(phi));
        if (directional) {
            // Uniform in solid angle within the cone.
            float cos_theta = 1.0 - u.x * (1.0 - cos_max);
            float sin_theta = sqrt(max(1.0 - cos_theta * cos_theta, 0.0));
            vec3 d = (t * around.x + b * around.y) * sin_theta + centre * cos_theta;
            open += ray_open(origin, n, d, UNBOUNDED);
        } else {
            // Uniform over the disc facing p.
            vec3 target = light_position + (t * around.x + b * around.y) * (radius * sqrt(u.x));
            vec3 to_target = target - origin;
            float distance = length(to_target);
            open += ray_open(origin, n, to_target / distance, distance - pc.ray_offset);
        }
    }
    return open / float(RAYS);
}
#endif

// Visibility of shadowed light `index` at p: its map's, times the contact
// shadow where contact shadows are on (or traced: FILTER_MODE 7).
float map_light_shadow(uint index, vec3 p, vec3 n, float view_depth, vec2 pixel) {
    map_blocker = 1e30;
    uvec4 info = shadow_lights[index].info;
    uint kind = info.z;
    if (kind == SHADOW_NONE || info.y == 0u) {
        return 1.0;
    }
    if (kind != SHADOW_DIRECTIONAL) {
        // Beyond a local light's range it adds nothing: skip the lookup.
        vec3 d = p - shadow_lights[index].position.xyz;
        float range = shadow_lights[index].params.x;
        if (dot(d, d) > range * range) {
            return 1.0;
        }
    }
#if FILTER_MODE == 7
    return traced_light(index, kind, p, n, pixel);
#endif
    uint first = info.x;
    if (kind == SHADOW_DIRECTIONAL) {
        vec3 l = -views[first].light_axis.xyz;
        vec4 s_lo = shadow_lights[index].splits_lo, s_hi = shadow_lights[index].splits_hi;
        vec4 b_lo = shadow_lights[index].blend_lo, b_hi = shadow_lights[index].blend_hi;
        uint count = info.y;
        uint cascade = 8u;
        float split = s_lo.x, blend = b_lo.x;
        // Unrolled selection: local arrays indexed dynamically are slow on CPUs.
        for (uint c = 0u; c < 8u; ++c) {
            split = c < 4u ? s_lo[c] : s_hi[c - 4u];
            blend = c < 4u ? b_lo[c] : b_hi[c - 4u];
            if (c >= count || view_depth <= split) {
                cascade = c;
                break;
            }
        }
        float vis = 1.0; // beyond the shadow distance the map says nothing
        if (cascade < count) {
            vis = shadow_visibility(first + cascade, index, p, n, l, pixel);
            // Blend into the next cascade over the end of this slice (both maps cover the band).
            float band = split - blend;
            if (cascade + 1u < count && band > 0.0 && view_depth > blend) {
                float next = shadow_visibility(first + cascade + 1u, index, p, n, l, pixel);
                vis = mix(vis, next, clamp((view_depth - blend) / band, 0.0, 1.0));
            }
        }
        return with_contact(vis, p, n, l, 1e30, pixel);
    }
    vec3 to_point = p - shadow_lights[index].position.xyz;
    vec3 l = -normalize(to_point);
    float reach = length(to_point);
    if (kind == SHADOW_SPOT) {
        return with_contact(shadow_visibility(first, index, p, n, l, pixel), p, n, l, reach, pixel);
    }
    uint face = cube_face(to_point);
    int view_index = face < 4u ? shadow_lights[index].faces_lo[face] : shadow_lights[index].faces_hi[face - 4u];
    float vis = view_index < 0 ? 1.0 : shadow_visibility(uint(view_index), index, p, n, l, pixel);
    return with_contact(vis, p, n, l, reach, pixel);
}

#if HYBRID_RAYS > 0
// The pixel's surface point snapped by a camera ray (snapped_to_surface),
// made once per pixel when its first lookup is traced.
bool hybrid_snapped = false;
vec3 hybrid_point;

// Light `index` traced with HYBRID_RAYS rays at the pixel's surface point
// (p rebuilt from depth, normal n).
float traced_lookup(uint index, vec3 p, vec3 n, vec2 pixel) {
    if (!hybrid_snapped) {
        hybrid_point = snapped_to_surface((pixel + 0.5) * frame.viewport.zw, p, pc.ray_offset);
        hybrid_snapped = true;
    }
    return traced_light(index, shadow_lights[index].info.z, hybrid_point, n, pixel);
}
#endif

// Visibility of shadowed light `index` at p (view depth `view_depth`,
// normal n) seen through `pixel`: the map's, and with the hybrid, where
// the map cannot decide, HYBRID_RAYS traced rays' instead.
float light_shadow(uint index, vec3 p, vec3 n, float view_depth, vec2 pixel) {
    map_unsure = false;
    lookup_traced = false;
    map_texel = 0.0;
    map_found_blocker = false;
    float vis = map_light_shadow(index, p, n, view_depth, pixel);
#if HYBRID_RAYS > 0
    // A map whose texels cover more than HYBRID_FOOTPRINT pixels on screen
    // draws its shadows coarser than the image: where its blocker search
    // found a caster, rays decide (umbrae and lit sides that its blocky
    // edges and lost thin casters would get wrong).
    float pixel_size = frame.proj[2][3] == 0.0
        ? 2.0 / (frame.proj[1][1] * frame.viewport.y)
        : 2.0 * view_depth / (frame.proj[1][1] * frame.viewport.y);
    map_unsure = map_unsure || (map_found_blocker && map_texel > HYBRID_FOOTPRINT * abs(pixel_size));
    invocation_evaluations += 1u;
    lookup_traced = map_unsure;
    if (map_unsure) {
        invocation_full += 1u;
#if !DEFER_TRACING
        vis = traced_lookup(index, p, n, pixel);
#endif
    }
#endif
    return vis;
}

#if DEFERRED_STAGE == 1
void main() {
    trace_groups[0] = (min(trace_count, trace_capacity()) + 63u) / 64u;
    trace_groups[1] = 1u;
    trace_groups[2] = 1u;
    trace_groups[3] = 0u;
}
#elif DEFERRED_STAGE == 2
void main() {
    uint i = gl_GlobalInvocationID.x;
    if (i >= min(trace_count, trace_capacity())) {
        return;
    }
    uvec2 item = trace_items[i];
    ivec2 pixel = ivec2(item.x & 0xffffu, item.x >> 16);
    int layer = int(item.y & 0xffffu);
    uint bits = item.y >> 16;
    // The point and normal the lookup pass used.
    vec2 uv = (vec2(pixel) + 0.5) * frame.viewport.zw;
    vec3 p = world_from_depth(frame.inv_view_proj, uv, texelFetch(gbuffer_depth, pixel, 0).r);
    vec3 n = normalize(texelFetch(gbuffer_normal, pixel, 0).xyz);
    vec4 result = imageLoad(shadow_mask, ivec3(pixel, layer));
    for (uint c = 0u; c < 4u; ++c) {
        if ((bits & (1u << c)) != 0u) {
            result[c] = traced_lookup(uint(layer) * 4u + c, p, n, vec2(pixel));
        }
    }
    imageStore(shadow_mask, ivec3(pixel, layer), result);
}
#else

void main() {
    ivec2 pixel = ivec2(gl_GlobalInvocationID.xy);
    uint layer = gl_GlobalInvocationID.z;
#if COUNTING && !SUBGROUP_COUNTING
    if (gl_LocalInvocationIndex == 0u) {
        group_full = 0u;
        group_evaluations = 0u;
    }
    barrier();
#endif
    bool inside = pixel.x < int(frame.viewport.x) && pixel.y < int(frame.viewport.y) && layer < pc.layer_count;
    float depth = inside ? texelFetch(gbuffer_depth, pixel, 0).r : 1.0;
#if OUTPUT_DIRECT
    vec3 direct = vec3(0.0);
    if (depth < 1.0) {
        vec3 p = world_from_depth(frame.inv_view_proj, (vec2(pixel) + 0.5) * frame.viewport.zw, depth);
#if FILTER_MODE == 7
        p = snapped_to_surface((vec2(pixel) + 0.5) * frame.viewport.zw, p, pc.ray_offset);
#endif
        vec3 n = normalize(texelFetch(gbuffer_normal, pixel, 0).xyz);
        float view_depth = -(frame.view * vec4(p, 1.0)).z;
        LightCursor cursor = light_cursor(pixel, frame.viewport.x, pc.light_count);
        uint i;
        while (next_light(cursor, i)) {
            // Only lights that reach p are looked up.
            vec3 irradiance = light_irradiance(lights[i], p, n);
            if (any(greaterThan(irradiance, vec3(0.0)))) {
                direct += irradiance * light_shadow(i, p, n, view_depth, vec2(pixel));
            }
        }
#if OUTPUT_DIRECT == 2
        vec3 albedo = texelFetch(gbuffer_base_color, pixel, 0).rgb;
        direct = shaded_radiance(albedo, direct, n, pixel, pc.shading_flags, pc.sky_intensity);
    } else {
        direct = frame.background.rgb;
#endif
    }
    if (inside) {
        imageStore(direct_light, pixel, vec4(direct, 1.0));
    }
#else
    vec4 result = vec4(1.0);
    vec4 traced = vec4(0.0);
#if FLOOR
    // The benchmark's floor: the same reads and writes, no lookup.
    if (depth < 1.0) {
        result.xyz = clamp(texelFetch(gbuffer_normal, pixel, 0).xyz * 0.5 + depth, 0.0, 1.0);
    }
#else
    if (depth < 1.0) {
        vec2 uv = (vec2(pixel) + 0.5) * frame.viewport.zw;
        vec3 p = world_from_depth(frame.inv_view_proj, uv, depth);
#if FILTER_MODE == 7
        p = snapped_to_surface(uv, p, pc.ray_offset);
#endif
        vec3 n = normalize(texelFetch(gbuffer_normal, pixel, 0).xyz);
        float view_depth = -(frame.view * vec4(p, 1.0)).z;
#if LIGHT_LISTS
        // The layer's four lights are four consecutive bits of one word.
        uint listed = light_words[light_list_base(pixel, frame.viewport.x, pc.light_count) + layer / 8u]
            >> (layer % 8u * 4u);
#else
        uint listed = 0xfu;
#endif
        uint deferred = 0u;
        for (uint c = 0u; c < 4u; ++c) {
            uint index = layer * 4u + c;
            if (index < pc.light_count && (listed & (1u << c)) != 0u) {
                result[c] = light_shadow(index, p, n, view_depth, vec2(pixel));
                traced[c] = lookup_traced ? 1.0 : 0.0;
                deferred |= lookup_traced ? 1u << c : 0u;
            }
        }
#if DEFER_TRACING
        if (deferred != 0u) {
            uint slot = atomicAdd(trace_count, 1u);
            if (slot < trace_capacity()) {
                trace_items[slot] = uvec2(uint(pixel.x) | uint(pixel.y) << 16, layer | deferred << 16);
            } else {
                for (uint c = 0u; c < 4u; ++c) {
                    if ((deferred & (1u << c)) != 0u) {
                        result[c] = traced_lookup(layer * 4u + c, p, n, vec2(pixel));
                    }
                }
            }
        }
#endif
    }
#endif
    if (inside) {
        imageStore(shadow_mask, ivec3(pixel, int(layer)), result);
#if TRACED_OUTPUT
        imageStore(traced_mask, ivec3(pixel, int(layer)), traced);
#endif
    }
#endif
#if COUNTING && SUBGROUP_COUNTING
    // One global atomic per subgroup: the fraction of lookups that took the full kernel.
    uint subgroup_full = subgroupAdd(invocation_full);
    uint subgroup_evaluations = subgroupAdd(invocation_evaluations);
    if (subgroupElect()) {
        atomicAdd(counters.full_kernel, subgroup_full);
        atomicAdd(counters.evaluations, subgroup_evaluations);
    }
#elif COUNTING
    // One global atomic per workgroup: the fraction of lookups that took the full kernel.
    atomicAdd(group_full, invocation_full);
    atomicAdd(group_evaluations, invocation_evaluations);
    barrier();
    if (gl_LocalInvocationIndex == 0u) {
        atomicAdd(counters.full_kernel, group_full);
        atomicAdd(counters.evaluations, group_evaluations);
    }
#endif
}
#endif
