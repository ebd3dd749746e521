// Tiled light lists (written by light_lists.glsl) and a cursor over the
// lights a pixel must visit. A shader that reads lists defines
// LIGHT_LISTS_BINDING (the binding of the lists buffer) before including
// this file; without it the cursor visits every light.
#ifndef COMMON_LIGHT_LISTS_GLSL
#define COMMON_LIGHT_LISTS_GLSL

// Side of a light-list tile in pixels (crates/passes/src/light_lists.rs: TILE).
#define LIGHT_TILE 16

// Words of 32 light bits per tile.
uint light_list_words(uint light_count) {
    return (light_count + 31u) / 32u;
}

// Index of the first word of the list of the tile holding `pixel`, for a
// viewport `width` pixels wide.
uint light_list_base(ivec2 pixel, float width, uint light_count) {
    uint tiles_x = (uint(width) + uint(LIGHT_TILE) - 1u) / uint(LIGHT_TILE);
    uvec2 tile = uvec2(pixel) / uint(LIGHT_TILE);
    return (tile.y * tiles_x + tile.x) * light_list_words(light_count);
}

#ifdef LIGHT_LISTS_BINDING
layout(set = 0, binding = LIGHT_LISTS_BINDING) readonly buffer LightLists { uint light_words[]; };
#endif

// Walks a pixel's lights in ascending order (so sums come out the same
// with and without lists):
//   LightCursor c = light_cursor(pixel, width, count); uint i;
//   while (next_light(c, i)) { ... }
struct LightCursor {
    uint base;  // first word of the tile's list
    uint word;  // word being walked (wraps from ~0 to 0 on the first step)
    uint bits;  // lights of `word` not yet visited
    uint count; // lights in the frame
};

LightCursor light_cursor(ivec2 pixel, float width, uint light_count) {
    LightCursor c;
    c.base = light_list_base(pixel, width, light_count);
    c.word = 0xffffffffu;
    c.bits = 0u;
    c.count = light_count;
    return c;
}

bool next_light(inout LightCursor c, out uint index) {
    while (c.bits == 0u) {
        c.word += 1u;
        if (c.word >= light_list_words(c.count)) {
            index = 0u;
            return false;
        }
#ifdef LIGHT_LISTS_BINDING
        c.bits = light_words[c.base + c.word];
#else
        uint rest = c.count - c.word * 32u;
        c.bits = rest >= 32u ? 0xffffffffu : (1u << rest) - 1u;
#endif
    }
    index = c.word * 32u + uint(findLSB(c.bits));
    c.bits &= c.bits - 1u;
    return true;
}

#endif
