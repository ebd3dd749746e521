// Shared by the ambient-occlusion passes (ssao.glsl, ssdo.glsl, ao_blur.glsl):
// view-space reconstruction from hardware depth, per-pixel noise, sampling
// helpers and the layout every AO compute pass uses.
//
// All AO math runs in view space (right-handed, -Z forward). Positions are
// rebuilt from the projection matrix alone, so perspective and orthographic
// cameras both work and no inverse matrix is needed per pixel.
#ifndef AO_COMMON_GLSL
#define AO_COMMON_GLSL
#include "common/frame.glsl"
#include "common/sampling.glsl"

const float AO_PI = 3.14159265358979;

// One layout for every AO compute pass (crates/passes/src/ao/mod.rs,
// `layout`): each pass uses the bindings it needs.
layout(set = 0, binding = 0) uniform Frame { FrameData frame; };
// The working-resolution surface: the G-buffer's normal image at full
// resolution, ao.downsample's copy at half: xyz = world unit normal, w =
// view-space z (negative; 0 where no surface is, see ao_is_surface): depth
// and normal in one fetch per tap, and no pass to pack them.
layout(set = 0, binding = 1) uniform sampler2D work_surface;

// What the passes hand to each other (crates/passes/src/ao/mod.rs, AoValue):
// AO_BENT_NORMAL 1: visibility and world bent normal (RGBA16F); 0: the
// visibility alone (R16F). AO_VALUE is the type a filter blends, AO_VALUE_OF(texel) reads it.
#ifndef AO_BENT_NORMAL
#define AO_BENT_NORMAL 1
#endif
#ifndef AO_VALUE_FORMAT
#define AO_VALUE_FORMAT rgba16f
#endif
#if AO_BENT_NORMAL
#define AO_VALUE vec4
#define AO_VALUE_OF(texel) (texel)
#else
#define AO_VALUE float
#define AO_VALUE_OF(texel) ((texel).r)
#endif

layout(push_constant) uniform AoPush {
    uvec2 size;      // working resolution in pixels
    float radius;    // world-space radius R of the occlusion definition
    uint samples;    // samples (hemisphere, disc, ssdo) or taps per pixel (horizon)
    uint aux;        // horizon: slices; hemisphere: points per ray; blur: direction (0 x, 1 y); ssdo: flags
    float aux_f;     // ssdo: bounce strength
    float aux_f2;    // ssdo: sky intensity
    float aux_f3;    // hemisphere, ssdo: distance jitter (0: test points at R)
} pc;

// What the AO passes write where no surface is: full visibility with the
// camera-facing normal, and no SSDO irradiance.
const vec4 AO_BACKGROUND = vec4(1.0, 0.5, 0.5, 1.0);
const vec4 AO_BACKGROUND_IRRADIANCE = vec4(0.0, 0.0, 0.0, 1.0);

// Whether a working-surface texel holds a surface (not background).
bool ao_is_surface(vec4 packed) {
    return packed.w < 0.0;
}

// View-space position seen at uv (0..1, top-left origin) at view-space z.
// Inverts clip.xy = P[0..1] (x, y, z, 1) (column-major P[col][row]): exact
// for perspective (finite or infinite far) and orthographic matrices.
vec3 ao_view_position(vec2 uv, float z) {
    mat4 P = frame.proj;
    float w = P[2][3] * z + P[3][3];
    vec2 ndc = uv * 2.0 - 1.0;
    float x = (ndc.x * w - P[2][0] * z - P[3][0]) / P[0][0];
    float y = (ndc.y * w - P[2][1] * z - P[3][1]) / P[1][1];
    return vec3(x, y, z);
}

// uv (0..1) of a view-space point.
vec2 ao_project(vec3 v) {
    vec4 clip = frame.proj * vec4(v, 1.0);
    return clip.xy / clip.w * 0.5 + 0.5;
}

// Pixels per world unit at view-space point v, vertically (the projected
// size of the radius for screen-space kernels).
float ao_pixels_per_unit(vec3 v) {
    mat4 P = frame.proj;
    float w = P[2][3] * v.z + P[3][3];
    return abs(P[1][1]) * 0.5 * float(pc.size.y) / max(w, 1e-6);
}

// World normal -> view space (the view matrix is a rigid transform).
vec3 ao_view_normal(vec3 world) {
    return normalize(mat3(frame.view) * world);
}

// View-space direction -> world space.
vec3 ao_world_direction(vec3 view_dir) {
    return transpose(mat3(frame.view)) * view_dir;
}

// Interleaved gradient noise (Jimenez 2014): a per-pixel value in [0, 1)
// whose neighbours differ a lot, which the 9-tap blur then averages out.
float ao_ign(vec2 pixel) {
    return fract(52.9829189 * fract(dot(pixel, vec2(0.06711056, 0.00583715))));
}

// 4x4 ordered-dither value in (0, 1), a second per-pixel offset that is
// decorrelated from the gradient noise.
float ao_bayer4(ivec2 p) {
    int x = p.x & 3, y = p.y & 3;
    int b2_lo = (((x ^ y) & 1) << 1) | (y & 1);
    int b2_hi = ((((x >> 1) ^ (y >> 1)) & 1) << 1) | ((y >> 1) & 1);
    return (float(b2_lo * 4 + b2_hi) + 0.5) / 16.0;
}

// The sampling pattern's offset in time: frame.counts.y counts the frames
// of temporal accumulation (0 without it, which leaves every pattern as it
// is), and the pattern's two per-pixel values move along the R2 sequence,
// so the samples a pixel accumulates over frames stay evenly spread.
// Shifting a whole 4x4 block's values by one amount keeps them one
// stratified set, which the blur still averages out.
vec2 ao_time_offset() {
    return fract(float(frame.counts.y) * vec2(0.7548776662, 0.5698402910));
}


// The azimuth rotation that goes with ao_bayer4: the bit-reversed 4x4
// index, so over each 4x4 block the (stratum offset, rotation) pairs form a
// 16-point Hammersley set and the blur's 4x4 average sees the block's
// samples as one stratified set.
float ao_block_rotation(ivec2 p) {
    return radical_inverse(uint(ao_bayer4(p) * 16.0));
}

// The azimuth direction (cos, sin) of Hammersley sample i rotated by
// `rotation` (turns): the angle 2 pi (ri(i) + rotation). For i = 4m + j,
// ri(i) = ri(4m) + ri(j) with ri(j) in {0, 1/2, 1/4, 3/4}, so the four
// samples of a group are one angle turned by quarter turns: one sine and
// cosine per group (kept in `group`, refreshed when j = 0) instead of one
// per sample.
vec2 ao_azimuth(uint i, float rotation, inout vec2 group) {
    if ((i & 3u) == 0u) {
        float phi = 2.0 * AO_PI * (radical_inverse(i) + rotation);
        group = vec2(cos(phi), sin(phi));
    }
    vec2 d = (i & 2u) != 0u ? vec2(-group.y, group.x) : group;
    return (i & 1u) != 0u ? -d : d;
}


bool ao_on_screen(vec2 uv) {
    return all(greaterThanEqual(uv, vec2(0.0))) && all(lessThan(uv, vec2(1.0)));
}

// The surface seen at a sample's pixel, as a point and its plane.
struct AoSurface {
    bool valid;     // on screen and not background
    vec3 position;  // view space, at the texel centre
    vec3 normal;    // view space
};

AoSurface ao_surface_at(vec2 uv) {
    AoSurface s;
    s.valid = false;
    s.position = vec3(0.0);
    s.normal = vec3(0.0, 0.0, 1.0);
    if (!ao_on_screen(uv)) {
        return s;
    }
    ivec2 texel = clamp(ivec2(uv * vec2(pc.size)), ivec2(0), ivec2(pc.size) - 1);
    vec4 packed = texelFetch(work_surface, texel, 0);
    if (!ao_is_surface(packed)) {
        return s;
    }
    s.valid = true;
    s.position = ao_view_position((vec2(texel) + 0.5) / vec2(pc.size), packed.w);
    // The G-buffer stores unit normals: a rotation keeps them unit.
    s.normal = mat3(frame.view) * packed.xyz;
    return s;
}

// The point of q's tangent plane on the camera ray through the exact uv
// (q = ao_surface_at(uv), reconstructed at its texel's centre). Taps at
// fractional positions then stay on their screen line (in GTAO's slice)
// instead of jumping up to half a texel sideways: on a tilted plane that
// jump reads as a raised horizon, i.e. self-occlusion. Planes are exact.
// Returns false where the ray runs within 0.06 degrees of q's plane (seen
// exactly edge-on, the surface says nothing about the ray's point).
bool ao_plane_point(AoSurface q, vec2 uv, out vec3 point) {
    vec3 a = ao_view_position(uv, q.position.z);
    // The camera ray's direction: through the eye (perspective) or along -Z.
    vec3 r = frame.proj[2][3] == 0.0 ? vec3(0.0, 0.0, -1.0) : a;
    float rn = dot(r, q.normal);
    point = q.position;
    if (abs(rn) <= 1e-3 * length(r)) {
        return false;
    }
    point = a + r * (dot(q.position - a, q.normal) / rn);
    return true;
}

// Whether the ray from p (normal n) to sample point s is blocked by the
// surface q seen at s's pixel, under the depth buffer's "solid behind every
// visible surface" assumption, restricted to occluders that can matter:
// - s lies behind q's tangent plane (by more than a small epsilon): the
//   ray entered the solid. A plane test rather than a depth compare is exact
//   on planes at every angle (the texel centre's depth is never compared
//   with a point half a texel away), so planes never occlude themselves;
// - q lies above p's tangent plane: a surface below it cannot cover any
//   direction of p's hemisphere (no darkening at convex edges, where s
//   lands behind the adjacent face);
// - q is within 2R of p: the crossing itself is within R (s is), and the
//   visible point of the occluder lies along the camera ray from there, up
//   to about R farther. An object floating far in front of p never counts:
//   no halos.
bool ao_blocked(vec3 p, vec3 n, vec3 s, AoSurface q, float radius) {
    if (!q.valid) {
        return false;
    }
    float eps = 0.002 * abs(p.z) + 0.01 * radius;
    vec3 to_q = q.position - p;
    return dot(s - q.position, q.normal) < -eps
        && dot(to_q, n) > eps
        && dot(to_q, to_q) < 4.0 * radius * radius;
}

// Encodes a unit vector into 0..1, the ambient-visibility image's convention.
vec3 ao_encode_direction(vec3 d) {
    return d * 0.5 + 0.5;
}

#endif
