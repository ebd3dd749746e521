// Ray queries against the scene's acceleration structures
// (crates/passes/src/ray_scene.rs), shared by the passes that trace
// (shadow_resolve.glsl's traced filters, rtao.glsl): the bindings of the
// traced layout, alpha-tested candidates, occlusion rays and the snapping
// of a pixel's point onto the surface its camera ray hits.
//
// The including shader enables GL_EXT_ray_query and
// GL_EXT_nonuniform_qualifier and declares `frame` (common/frame.glsl)
// first. The bindings are the traced layout's (crates/passes/src/shadow/
// resolve.rs, traced_layout), which every pass that traces shares.
#ifndef RAY_QUERIES_GLSL
#define RAY_QUERIES_GLSL

layout(set = 0, binding = 13) uniform accelerationStructureEXT scene_rays;
// What alpha-masked hits are tested with (crate::ray_scene::RayMaterials):
// per mesh (the instance's custom index) its first index, first vertex and
// material; the scene's indices and attributes (6 words per vertex: normal,
// uv, packed RGBA8 colour); per material its alpha factor, cutoff and
// texture (bits; 0xffffffff: none); set 1 the textures.
layout(set = 0, binding = 15) readonly buffer RayMeshes { uvec4 ray_meshes[]; };
layout(set = 0, binding = 16) readonly buffer SceneIndices { uint scene_indices[]; };
layout(set = 0, binding = 17) readonly buffer SceneAttributes { uint scene_attributes[]; };
layout(set = 0, binding = 18) readonly buffer RayMaterials { vec4 ray_materials[]; };
layout(set = 1, binding = 0) uniform sampler2D ray_textures[];

// Whether the candidate hit of `query` (on an alpha-masked mesh) is
// solid: alpha = factor x vertex colour x texture at the hit, at least the
// cutoff, as the shadow maps and the reference cut it out.
bool candidate_is_solid(rayQueryEXT query) {
    uvec4 mesh = ray_meshes[rayQueryGetIntersectionInstanceCustomIndexEXT(query, false)];
    uint first = mesh.x + 3u * uint(rayQueryGetIntersectionPrimitiveIndexEXT(query, false));
    vec2 b = rayQueryGetIntersectionBarycentricsEXT(query, false);
    vec3 w = vec3(1.0 - b.x - b.y, b.x, b.y);
    vec2 uv = vec2(0.0);
    float vertex_alpha = 0.0;
    for (uint k = 0u; k < 3u; ++k) {
        uint base = 6u * (mesh.y + scene_indices[first + k]);
        uv += w[k] * vec2(uintBitsToFloat(scene_attributes[base + 3u]),
                          uintBitsToFloat(scene_attributes[base + 4u]));
        vertex_alpha += w[k] * float(scene_attributes[base + 5u] >> 24u) / 255.0;
    }
    vec4 material = ray_materials[mesh.z];
    float alpha = material.x * vertex_alpha;
    uint texture_index = floatBitsToUint(material.z);
    if (texture_index != 0xffffffffu) {
        alpha *= textureLod(ray_textures[nonuniformEXT(texture_index)], uv, 0.0).a;
    }
    return alpha >= material.y;
}

// Whether the ray origin + t d (d unit) meets a solid triangle for
// 0 < t < t_max (opaque meshes end the traversal at once; masked ones hand
// each candidate to candidate_is_solid).
bool ray_blocked(vec3 origin, vec3 d, float t_max) {
    rayQueryEXT query;
    rayQueryInitializeEXT(query, scene_rays, gl_RayFlagsTerminateOnFirstHitEXT, 0xffu, origin, 0.0,
                          d, t_max);
    while (rayQueryProceedEXT(query)) {
        if (rayQueryGetIntersectionTypeEXT(query, false) == gl_RayQueryCandidateIntersectionTriangleEXT
            && candidate_is_solid(query)) {
            rayQueryConfirmIntersectionEXT(query);
        }
    }
    return rayQueryGetIntersectionTypeEXT(query, true) != gl_RayQueryCommittedIntersectionNoneEXT;
}

// The surface point seen through the pixel at uv, where the position
// rebuilt from depth, p, is: the hit of the ray through the pixel's centre,
// where it lies within a rounding tolerance of p (else p). As the reference
// snaps its points: from far off, depth rounding moves p by centimetres,
// sideways too, which would decide grazing rays differently. The ray runs
// from the near plane through depth 0.5 (a few near distances away), two
// points that 32-bit arithmetic rebuilds precisely, not toward p.
vec3 snapped_to_surface(vec2 uv, vec3 p, float ray_offset) {
    vec3 near = world_from_depth(frame.inv_view_proj, uv, 0.0);
    vec3 d = world_from_depth(frame.inv_view_proj, uv, 0.5) - near;
    float distance = length(p - near);
    if (!(distance > 0.0) || !(length(d) > 0.0)) {
        return p;
    }
    d = normalize(d);
    float tolerance = 0.005 * distance + 4.0 * ray_offset;
    rayQueryEXT query;
    rayQueryInitializeEXT(query, scene_rays, gl_RayFlagsNoneEXT, 0xffu, near, 0.0, d,
                          distance + tolerance);
    while (rayQueryProceedEXT(query)) {
        if (rayQueryGetIntersectionTypeEXT(query, false) == gl_RayQueryCandidateIntersectionTriangleEXT
            && candidate_is_solid(query)) {
            rayQueryConfirmIntersectionEXT(query);
        }
    }
    if (rayQueryGetIntersectionTypeEXT(query, true) == gl_RayQueryCommittedIntersectionNoneEXT) {
        return p;
    }
    float t = rayQueryGetIntersectionTEXT(query, true);
    return abs(t - distance) <= tolerance ? near + d * t : p;
}

#endif
