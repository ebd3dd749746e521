// Cluster culling on the device: for every view of the frame (the camera
// and each shadow tile drawn this frame) and every cluster of the scene,
// keep the cluster when its box meets the view's frustum and, for
// one-sided clusters in views that cull back faces, when not all of its
// triangles face away; write an indexed indirect draw for each kept
// cluster into the view's list for its pipeline, and the list's count.
//
// Occlusion culling, for the camera (the view with flags.y set), runs in
// two phases. OCCLUSION_PHASE 1 keeps only the clusters that were visible
// last frame (the visibility buffer); they are drawn, and the depth
// pyramid is built from their depth. OCCLUSION_PHASE 2 runs over the
// camera alone: a cluster whose box lies wholly behind the pyramid is
// hidden; one that is not hidden and was not drawn in phase 1 is drawn
// now; and every cluster's visibility is stored for the next frame.
//
// One workgroup per view. Each invocation takes a contiguous run of
// clusters: it counts what it keeps, the counts are scanned in shared
// memory, and then it writes its run at the scanned offsets. So the
// commands stay in cluster order (the draw order, and with it the image,
// is the same every run) without atomics, with two barriers per view.
#version 460

layout(local_size_x = 64) in;

// See crates/passes/src/cluster_cull.rs for the records' layouts.
struct Cluster {
    vec4 min_first;   // box min; w: first index (bits)
    vec4 max_count;   // box max; w: index count (bits)
    vec4 cone_axis;   // unit axis; w: cos of the half-angle (<= 0: no cone)
    vec4 cone_sphere; // bounding sphere centre and radius
    uvec4 info;       // material, class bits, vertex offset (bits), sin of the half-angle (bits)
};

struct CullView {
    mat4 view_proj;   // world to clip (for the occlusion test)
    vec4 planes[6];   // inward frustum planes: dot(n, p) + w >= 0 inside
    vec4 eye;         // w = 1: camera position; w = 0: direction of view
    uvec4 lists;      // first command of each of the view's four lists
    uvec4 flags;      // x: cull back faces and keep one-sided clusters apart;
                      // y: occlusion-culled (the camera)
};

struct DrawCommand {
    uint index_count;
    uint instance_count;
    uint first_index;
    int vertex_offset;
    uint first_instance;
};

layout(set = 0, binding = 0) readonly buffer Clusters { Cluster clusters[]; };
layout(set = 0, binding = 1) readonly buffer Views { CullView views[]; };
layout(set = 0, binding = 2) writeonly buffer Commands { DrawCommand commands[]; };
// Per view, 8 words: the four lists' counts, triangles kept, clusters
// outside the frustum, clusters facing away, clusters deferred (phase 1:
// left to phase 2; phase 2: hidden or drawn already).
layout(set = 0, binding = 3) writeonly buffer Counts { uint counts[]; };

#ifdef OCCLUSION_PHASE
// Per cluster: 1 when the camera saw it last frame.
layout(set = 0, binding = 4) buffer Visibility { uint visible[]; };
#endif
#if defined(OCCLUSION_PHASE) && OCCLUSION_PHASE == 2
#include "common/depth_pyramid.glsl"
layout(set = 0, binding = 5) readonly buffer Pyramid { float pyramid[]; };
#endif

layout(push_constant) uniform Push {
    uint cluster_count;
    // The view of workgroup 0 (phase 2 culls the last view alone).
    uint first_view;
    // Whether the visibility buffer holds last frame's (else none was seen).
    uint history_valid;
    // Levels of the depth pyramid.
    uint pyramid_levels;
    // Size of the frame in pixels.
    vec2 screen;
    // Size of the pyramid's level 0.
    uvec2 pyramid_base;
} pc;

const uint CLASS_MASKED = 1u;
const uint CLASS_ONE_SIDED = 2u;
const uint OUTSIDE = 4u;
const uint FACING_AWAY = 5u;
// Phase 1: not seen last frame (left to phase 2). Phase 2: hidden, or
// drawn in phase 1 already.
const uint DEFERRED = 6u;

#if defined(OCCLUSION_PHASE) && OCCLUSION_PHASE == 2
// Whether the box lies wholly behind the depth pyramid: its nearest depth
// beyond the farthest depth of the pyramid texels covering its screen
// rectangle, read at the level where the rectangle spans at most 2x2.
bool hidden(vec3 lo, vec3 hi, mat4 view_proj) {
    vec2 rect_min = vec2(1e30);
    vec2 rect_max = vec2(-1e30);
    float nearest = 1.0;
    for (int i = 0; i < 8; i++) {
        vec3 corner = vec3(
            (i & 1) != 0 ? hi.x : lo.x,
            (i & 2) != 0 ? hi.y : lo.y,
            (i & 4) != 0 ? hi.z : lo.z);
        vec4 clip = view_proj * vec4(corner, 1.0);
        // A box reaching the eye's plane is never hidden.
        if (clip.w <= 1e-5) {
            return false;
        }
        vec3 ndc = clip.xyz / clip.w;
        vec2 pixel = (ndc.xy * 0.5 + 0.5) * pc.screen;
        rect_min = min(rect_min, pixel);
        rect_max = max(rect_max, pixel);
        nearest = min(nearest, ndc.z);
    }
    rect_min = clamp(rect_min, vec2(0.0), pc.screen - 1.0);
    rect_max = clamp(rect_max, vec2(0.0), pc.screen - 1.0);
    // Pyramid level L texels cover 2^(L+1) pixels.
    for (uint level = 0u; level < pc.pyramid_levels; level++) {
        float texel = float(2u << level);
        ivec2 a = ivec2(floor(rect_min / texel));
        ivec2 b = ivec2(floor(rect_max / texel));
        if (b.x - a.x > 1 || b.y - a.y > 1) {
            continue;
        }
        uvec2 size = pyramid_size(pc.pyramid_base, level);
        uint offset = pyramid_offset(pc.pyramid_base, level);
        ivec2 last = ivec2(size) - 1;
        float farthest = 0.0;
        for (int y = a.y; y <= b.y; y++) {
            for (int x = a.x; x <= b.x; x++) {
                uvec2 p = uvec2(min(ivec2(x, y), last));
                farthest = max(farthest, pyramid[offset + p.y * size.x + p.x]);
            }
        }
        return nearest > farthest;
    }
    return false;
}
#endif

// Whether every triangle within the cone faces away from the view: the
// least dot product of a normal in the cone with the direction from the
// eye to any point of the sphere is |d| cos(phi + theta) - r, which is
// dot(a, d) cos(theta) - |a x d| sin(theta) - r.
bool faces_away(Cluster c, CullView v) {
    vec3 axis = c.cone_axis.xyz;
    float cos_angle = c.cone_axis.w;
    if (cos_angle <= 0.0) {
        return false;
    }
    float sin_angle = uintBitsToFloat(c.info.w);
    bool perspective = v.eye.w > 0.5;
    vec3 d = perspective ? c.cone_sphere.xyz - v.eye.xyz : v.eye.xyz;
    float least = dot(axis, d) * cos_angle - length(cross(axis, d)) * sin_angle;
    float margin = perspective ? c.cone_sphere.w : 0.0;
    // A little slack for rounding: a cluster seen edge-on is kept.
    return least > margin + 1e-5 * length(d);
}

// The list cluster `index` goes to in view `v` (0..3), or OUTSIDE /
// FACING_AWAY / DEFERRED.
uint classify(uint index, Cluster c, CullView v) {
    vec3 lo = c.min_first.xyz;
    vec3 hi = c.max_count.xyz;
    if (any(greaterThan(lo, hi))) {
        return OUTSIDE;
    }
    for (int i = 0; i < 6; i++) {
        vec4 plane = v.planes[i];
        // The corner farthest along the normal: if it is outside, all are.
        vec3 far_corner = mix(lo, hi, greaterThanEqual(plane.xyz, vec3(0.0)));
        if (dot(plane.xyz, far_corner) + plane.w < 0.0) {
            return OUTSIDE;
        }
    }
    uint class_bits = c.info.y;
    bool split_sides = v.flags.x != 0u;
    bool one_sided = split_sides && (class_bits & CLASS_ONE_SIDED) != 0u;
    if (one_sided && faces_away(c, v)) {
        return FACING_AWAY;
    }
#ifdef OCCLUSION_PHASE
    if (v.flags.y != 0u) {
        bool seen = pc.history_valid != 0u && visible[index] != 0u;
#if defined(OCCLUSION_PHASE) && OCCLUSION_PHASE == 1
        if (!seen) {
            return DEFERRED;
        }
#else
        if (seen || hidden(lo, hi, v.view_proj)) {
            return DEFERRED;
        }
#endif
    }
#endif
    return (class_bits & CLASS_MASKED) | (one_sided ? CLASS_ONE_SIDED : 0u);
}


shared uvec4 run_offsets[64];
shared uvec4 run_stats[64];

void main() {
    uint view_index = pc.first_view + gl_WorkGroupID.x;
    uint t = gl_LocalInvocationID.x;
    CullView v = views[view_index];
    uint chunk = (pc.cluster_count + 63u) / 64u;
    uint begin = min(t * chunk, pc.cluster_count);
    uint end = min(begin + chunk, pc.cluster_count);

    uvec4 kept = uvec4(0u);
    uvec4 stats = uvec4(0u); // triangles, outside, facing away, deferred
    for (uint i = begin; i < end; i++) {
        Cluster c = clusters[i];
        uint list = classify(i, c, v);
        if (list < 4u) {
            kept[list] += 1u;
            stats.x += floatBitsToUint(c.max_count.w) / 3u;
        } else if (list == OUTSIDE) {
            stats.y += 1u;
        } else if (list == FACING_AWAY) {
            stats.z += 1u;
        } else {
            stats.w += 1u;
        }
    }
    run_offsets[t] = kept;
    run_stats[t] = stats;
    barrier();
    if (t == 0u) {
        uvec4 running = uvec4(0u);
        uvec4 totals = uvec4(0u);
        for (uint j = 0u; j < 64u; j++) {
            uvec4 n = run_offsets[j];
            run_offsets[j] = running;
            running += n;
            totals += run_stats[j];
        }
        uint base = view_index * 8u;
        for (uint k = 0u; k < 4u; k++) {
            counts[base + k] = running[k];
        }
        counts[base + 4u] = totals.x;
        counts[base + 5u] = totals.y;
        counts[base + 6u] = totals.z;
        counts[base + 7u] = totals.w;
    }
    barrier();
    uvec4 next = run_offsets[t];
    for (uint i = begin; i < end; i++) {
        Cluster c = clusters[i];
        uint list = classify(i, c, v);
#if defined(OCCLUSION_PHASE) && OCCLUSION_PHASE == 2
        // What the next frame's phase 1 draws: in view, facing it and not
        // hidden, whichever phase drew it. Read by classify above, written
        // here by the same invocation.
        bool seen = pc.history_valid != 0u && visible[i] != 0u;
        bool deferred_but_visible =
            list == DEFERRED && seen && !hidden(c.min_first.xyz, c.max_count.xyz, v.view_proj);
        visible[i] = (list < 4u || deferred_but_visible) ? 1u : 0u;
#endif
        if (list < 4u) {
            uint slot = v.lists[list] + next[list];
            next[list] += 1u;
            commands[slot] = DrawCommand(
                floatBitsToUint(c.max_count.w),
                1u,
                floatBitsToUint(c.min_first.w),
                int(c.info.z),
                c.info.x);
        }
    }
}
