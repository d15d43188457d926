// Reading the coarse level with the border rule, as values (for interpolation) or in the metric's value
// space. Expects `coarse_values` (image2D), `coarse_flags` (uimage2D) and `coarse_size` (ivec2).

vec4 coarse_raw(ivec2 p) { return imageLoad(coarse_values, p); }
bool coarse_bad(ivec2 p) { return (imageLoad(coarse_flags, p).r & FLAG_BAD) != 0u; }

vec4 to_value_space(vec4 v) {
#if VALUE_SPACE_LOG
    precise vec4 s = sign(v) * log2(1.0 + abs(v));
    return s;
#else
    return v;
#endif
}

vec4 coarse_tap(ivec2 p, bool metric_space) {
    vec4 v = coarse_raw(p);
    return metric_space ? to_value_space(v) : v;
}

// The coarse value at p, which may lie past the edge; `bad` tells whether any pixel it is made of is
// not finite. Extrapolation combines along x first, then along y (core/metrics.py: pad_level).
vec4 coarse_fetch(ivec2 p, bool metric_space, out bool bad) {
    ivec2 n = coarse_size;
    bool inx = p.x >= 0 && p.x < n.x;
    bool iny = p.y >= 0 && p.y < n.y;
    if (inx && iny) {
        bad = coarse_bad(p);
        return coarse_tap(p, metric_space);
    }
    int x0, x1, y0, y1;
    float wx0, wx1, wy0, wy1;
    border_axis(p.x, n.x, x0, x1, wx0, wx1);
    border_axis(p.y, n.y, y0, y1, wy0, wy1);
    if (wx1 == 0.0 && wy1 == 0.0) {  // clamped on both axes
        ivec2 q = ivec2(x0, y0);
        bad = coarse_bad(q);
        return coarse_tap(q, metric_space);
    }
    if (wy1 == 0.0) {  // past the edge in x only
        bad = coarse_bad(ivec2(x0, y0)) || coarse_bad(ivec2(x1, y0));
        precise vec4 r = wx0 * coarse_tap(ivec2(x0, y0), metric_space) + wx1 * coarse_tap(ivec2(x1, y0), metric_space);
        return r;
    }
    if (wx1 == 0.0) {  // past the edge in y only
        bad = coarse_bad(ivec2(x0, y0)) || coarse_bad(ivec2(x0, y1));
        precise vec4 r = wy0 * coarse_tap(ivec2(x0, y0), metric_space) + wy1 * coarse_tap(ivec2(x0, y1), metric_space);
        return r;
    }
    bad = coarse_bad(ivec2(x0, y0)) || coarse_bad(ivec2(x1, y0)) || coarse_bad(ivec2(x0, y1)) || coarse_bad(ivec2(x1, y1));
    precise vec4 row0 = wx0 * coarse_tap(ivec2(x0, y0), metric_space) + wx1 * coarse_tap(ivec2(x1, y0), metric_space);
    precise vec4 row1 = wx0 * coarse_tap(ivec2(x0, y1), metric_space) + wx1 * coarse_tap(ivec2(x1, y1), metric_space);
    precise vec4 r = wy0 * row0 + wy1 * row1;
    return r;
}
