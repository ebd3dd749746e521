// The material table of device-driven drawing (crates/passes/src/gbuffer.rs,
// `MaterialRecord`, `BindlessMaterials`): set 0 binding 1 the records, set 1
// every texture; a draw's material index is its instance index. Read by
// the G-buffer and by alpha-masked shadow casters.
#extension GL_EXT_nonuniform_qualifier : require

struct MaterialRecord {
    vec4 base_color;
    uint texture_index; // NO_TEXTURE: none
    float alpha_cutoff;
    uint pad0;
    uint pad1;
};
const uint NO_TEXTURE = 0xffffffffu;
layout(set = 0, binding = 1) readonly buffer Materials { MaterialRecord materials[]; };
layout(set = 1, binding = 0) uniform sampler2D textures[];

// The material's alpha-bearing colour at `uv`: its factor times its
// texture, if it has one.
vec4 material_color(MaterialRecord m, vec2 uv) {
    vec4 color = m.base_color;
    if (m.texture_index != NO_TEXTURE) {
        color *= texture(textures[nonuniformEXT(m.texture_index)], uv);
    }
    return color;
}
