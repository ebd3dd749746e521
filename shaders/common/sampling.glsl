// Sampling helpers shared by the passes that spread rays or samples
// (ao_common.glsl, shadow_resolve.glsl).
#ifndef COMMON_SAMPLING_GLSL
#define COMMON_SAMPLING_GLSL

// Van der Corput radical inverse in base 2 (the second Hammersley coordinate).
float radical_inverse(uint i) {
    return float(bitfieldReverse(i)) * 2.3283064365386963e-10;
}

// Orthonormal tangent frame around unit n (Duff et al. 2017, branch-free).
void orthonormal_basis(vec3 n, out vec3 t, out vec3 b) {
    float s = n.z >= 0.0 ? 1.0 : -1.0;
    float a = -1.0 / (s + n.z);
    float c = n.x * n.y * a;
    t = vec3(1.0 + s * n.x * n.x * a, s * c, -s * n.x);
    b = vec3(c, s + n.y * n.y * a, -n.y);
}

#endif
