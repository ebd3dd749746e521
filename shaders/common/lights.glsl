// The light list as the lighting pass reads it.
#ifndef COMMON_LIGHTS_GLSL
#define COMMON_LIGHTS_GLSL

const uint LIGHT_DIRECTIONAL = 0u;
const uint LIGHT_SPOT = 1u;
const uint LIGHT_POINT = 2u;

struct GpuLight {
    vec4 position_range;   // xyz: world position, w: range (0: infinite)
    vec4 direction_kind;   // xyz: direction the light travels, w: kind
    vec4 color_intensity;  // rgb: linear colour, a: intensity
    vec4 cone;             // x: cos(outer), y: 1 / (cos(inner) - cos(outer)), z: source radius
};

// Radiance scale and direction to the light for a surface point.
// Returns the unshadowed irradiance factor (without n.l); l is set to the
// unit vector from the point towards the light.
float light_attenuation(GpuLight light, vec3 p, out vec3 l) {
    uint kind = uint(light.direction_kind.w);
    if (kind == LIGHT_DIRECTIONAL) {
        l = -normalize(light.direction_kind.xyz);
        return 1.0;
    }
    vec3 to_light = light.position_range.xyz - p;
    float dist2 = max(dot(to_light, to_light), 1e-8);
    l = to_light * inversesqrt(dist2);
    float attenuation = 1.0 / dist2;
    float range = light.position_range.w;
    if (range > 0.0) {
        // Smooth window to zero at the range (as KHR_lights_punctual suggests).
        float ratio = dist2 / (range * range);
        float window = clamp(1.0 - ratio * ratio, 0.0, 1.0);
        attenuation *= window * window;
    }
    if (kind == LIGHT_SPOT) {
        float cos_angle = dot(-l, normalize(light.direction_kind.xyz));
        float t = clamp((cos_angle - light.cone.x) * light.cone.y, 0.0, 1.0);
        attenuation *= t * t;
    }
    return attenuation;
}

// The light's unshadowed irradiance at p with unit normal n: colour x
// intensity x attenuation x n.l, zero where it does not reach.
vec3 light_irradiance(GpuLight light, vec3 p, vec3 n) {
    vec3 l;
    float attenuation = light_attenuation(light, p, l);
    float n_dot_l = max(dot(n, l), 0.0);
    if (n_dot_l > 0.0 && attenuation > 0.0) {
        return light.color_intensity.rgb * light.color_intensity.a * attenuation * n_dot_l;
    }
    return vec3(0.0);
}

#endif
