// Layout of the depth pyramid's buffer (crates/passes/src/depth_pyramid.rs):
// level 0 is `base` texels, each next level halves rounding down (at
// least 1), rows of floats one level after another.

uvec2 pyramid_size(uvec2 base, uint level) {
    return max(base >> level, uvec2(1u));
}

uint pyramid_offset(uvec2 base, uint level) {
    uint offset = 0u;
    for (uint l = 0u; l < level; l++) {
        uvec2 s = pyramid_size(base, l);
        offset += s.x * s.y;
    }
    return offset;
}
