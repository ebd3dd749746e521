// Filterable shadow maps: what a texel of the moment atlas stores, and how
// visibility is bounded from filtered moments (shadow_moments.glsl writes
// them, shadow_resolve.glsl reads them). MOMENT_KIND and MOMENT_BITS select
// the variant (shadow/settings.rs, MomentKind).
#ifndef COMMON_MOMENTS_GLSL
#define COMMON_MOMENTS_GLSL

#define MOMENTS_VSM 0
#define MOMENTS_EVSM2 1
#define MOMENTS_EVSM4 2
#define MOMENTS_MSM 3
#ifndef MOMENT_KIND
#define MOMENT_KIND MOMENTS_VSM
#endif
#ifndef MOMENT_BITS
#define MOMENT_BITS 32
#endif

// Stored depth z of a view (params: y 1 for orthographic, z near, w far) as
// the moments hold it: linear in light-space distance, 0 at the near plane
// and 1 at the far one. Perspective depth crowds its precision near the
// light; the bounds assume depth differences mean distances.
float moment_depth(vec4 params, float z) {
    if (params.y > 0.5) {
        return z;
    }
    float near = params.z, far = params.w;
    return clamp(near * z / (far - z * (far - near)), 0.0, 1.0);
}

// The two exponential warps of depth d in 0..1 (mapped to -1..1 first, so
// that both use the whole range): exp(c+ x) and -exp(-c- x).
vec2 evsm_warp(float d, vec2 exponents) {
    float x = 2.0 * d - 1.0;
    return vec2(exp(exponents.x * x), -exp(-exponents.y * x));
}

// The moments of one depth sample.
vec4 depth_moments(float d, vec2 exponents) {
#if MOMENT_KIND == MOMENTS_VSM
    return vec4(d, d * d, 0.0, 0.0);
#elif MOMENT_KIND == MOMENTS_EVSM2
    float w = evsm_warp(d, exponents).x;
    return vec4(w, w * w, 0.0, 0.0);
#elif MOMENT_KIND == MOMENTS_EVSM4
    vec2 w = evsm_warp(d, exponents);
    return vec4(w.x, w.x * w.x, w.y, w.y * w.y);
#else
    float d2 = d * d;
    return vec4(d, d2, d2 * d, d2 * d2);
#endif
}

// 16-bit moment shadow maps store the four moments through a linear map
// that spreads them over 0..1 (Peters and Klein 2015, "optimized moment
// quantization"): the power moments of depths in 0..1 are nearly linearly
// dependent, and stored as they are, 16 bits lose the differences the
// bound needs. MSM_QUANTIZE * b + MSM_QUANTIZE_OFFSET lies in 0..1 for any
// mixture of depths in 0..1; MSM_DEQUANTIZE is its inverse.
const mat4 MSM_QUANTIZE = mat4(
    vec4(-2.07224649, 13.7948857237, 0.105877704, 9.7924062118),
    vec4(32.23703778, -59.4683975703, -1.9077466311, -33.7652110555),
    vec4(-68.571074599, 82.0359750338, 9.3496555107, 47.9456096605),
    vec4(39.3703274134, -35.364903257, -6.6543490743, -23.9728048165));
const vec4 MSM_QUANTIZE_OFFSET = vec4(0.035955884801, 0.0, 0.0, 0.0);
const mat4 MSM_DEQUANTIZE = mat4(
    vec4(0.2227744146, 0.1549679261, 0.1451988946, 0.1631274430),
    vec4(0.0771972861, 0.1394629427, 0.2120202157, 0.2591432266),
    vec4(0.7926986637, 0.7963415838, 0.7258694464, 0.6539092497),
    vec4(0.0319417555, -0.1722823173, -0.2758014811, -0.3376131734));

// Filtered moments as stored (the 16-bit MSM quantization applied).
vec4 stored_moments(vec4 m) {
#if MOMENT_KIND == MOMENTS_MSM && MOMENT_BITS == 16
    return MSM_QUANTIZE * m + MSM_QUANTIZE_OFFSET;
#else
    return m;
#endif
}

// Smallest depth variance the bounds assume, in moment depth units, for a
// view with params (z near, w far): a millimetre of depth deviation, or
// what rounding leaves of m2 - m1^2 if that is more (otherwise flat
// receivers flicker between lit and shadowed). 16-bit floats keep 11 bits,
// so their variance is only good to about 1e-4 at depth 0.5; 32-bit ones
// to about 1e-8. A floor fixed in moment units instead would be a
// deviation of range * sqrt(floor): centimetres in a sun's cascade, where
// receivers that near their casters would then lose their shadow.
#if MOMENT_BITS == 16
const float ROUNDING_VARIANCE = 1e-4;
#else
const float ROUNDING_VARIANCE = 1e-8;
#endif
float min_variance(vec4 params) {
    float deviation = 0.001 / max(params.w - params.z, 1e-6);
    return max(deviation * deviation, ROUNDING_VARIANCE);
}

// One-sided Chebyshev bound: the largest fraction of a filter region that
// can lie beyond depth t given the mean and mean square m, at least
// `min_variance` of variance.
float chebyshev(vec2 m, float t, float min_variance) {
    if (t <= m.x) {
        return 1.0;
    }
    float variance = max(m.y - m.x * m.x, min_variance);
    float d = t - m.x;
    return variance / (variance + d * d);
}

// Hamburger four-moment bound (Peters and Klein 2015): the fraction of the
// filter region nearer the light than z, at its sharpest over every depth
// distribution with moments b. b is first pulled a little toward a
// distribution of full rank, which rounding could otherwise make singular.
float hamburger_visibility(vec4 b, float z) {
#if MOMENT_BITS == 16
    const float moment_bias = 3e-5;
#else
    const float moment_bias = 3e-6;
#endif
    b = mix(b, vec4(0.5), moment_bias);
    // Solve H c = (1, z, z^2), H the Hankel matrix of (1, b), by its
    // L D L^T factorization.
    float d22 = b.y - b.x * b.x;
    float l32 = (b.z - b.x * b.y) / d22;
    float d33 = b.w - b.y * b.y - l32 * l32 * d22;
    float y2 = z - b.x;
    float y3 = z * z - b.y - l32 * y2;
    float c3 = y3 / d33;
    float c2 = y2 / d22 - l32 * c3;
    float c1 = 1.0 - b.x * c2 - b.y * c3;
    // The other two support points of the sharpest distribution: the roots
    // of c1 + c2 x + c3 x^2.
    float half_p = 0.5 * c2 / c3;
    float root = sqrt(max(half_p * half_p - c1 / c3, 0.0));
    float z2 = -half_p - root;
    float z3 = -half_p + root;
    float shadowed;
    if (z <= z2) {
        shadowed = 0.0;
    } else if (z <= z3) {
        shadowed = (z * z3 - b.x * (z + z3) + b.y) / ((z3 - z2) * (z - z2));
    } else {
        shadowed = 1.0 - (z2 * z3 - b.x * (z2 + z3) + b.y) / ((z - z2) * (z - z3));
    }
    return 1.0 - clamp(shadowed, 0.0, 1.0);
}

// Visibility at receiver depth d (moment depth, 0..1) from stored filtered
// moments m, at least `variance` of depth variance (min_variance).
float moment_visibility(vec4 m, float d, vec2 exponents, float variance) {
#if MOMENT_KIND == MOMENTS_VSM
    return chebyshev(m.xy, d, variance);
#elif MOMENT_KIND == MOMENTS_EVSM2 || MOMENT_KIND == MOMENTS_EVSM4
    // The depth variance floor scaled by the warp's slope at d.
    vec2 w = evsm_warp(d, exponents);
    vec2 slope = 2.0 * exponents * abs(w);
    float positive = chebyshev(m.xy, w.x, variance * slope.x * slope.x);
#if MOMENT_KIND == MOMENTS_EVSM4
    float negative = chebyshev(m.zw, w.y, variance * slope.y * slope.y);
    return min(positive, negative);
#else
    return positive;
#endif
#else
#if MOMENT_BITS == 16
    m = MSM_DEQUANTIZE * (m - MSM_QUANTIZE_OFFSET);
#endif
    return hamburger_visibility(m, d);
#endif
}

// Light-bleeding reduction: bounds below `amount` read as shadow and the
// rest is stretched over 0..1 (where two occluders overlap, the bound lets
// light through the nearer one's shadow).
float reduce_bleeding(float visibility, float amount) {
    return clamp((visibility - amount) / (1.0 - amount), 0.0, 1.0);
}

#endif
