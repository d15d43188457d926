// Sampler: bilinear point lookup of a source image stretched to the output (samplers/image.py).
// Manual bilinear with texelFetch, in the same float32 order as the numpy sampler, so both agree.
uniform sampler2D image_source;
uniform vec2 image_scale;  // source size / output size

vec4 pyramid_sample(vec2 pos) {
    precise vec2 s = pos * image_scale - 0.5;
    vec2 f0 = floor(s);
    precise vec2 fr = s - f0;
    ivec2 i0 = ivec2(f0);
    ivec2 hi = textureSize(image_source, 0) - 1;
    ivec2 a = clamp(i0, ivec2(0), hi), b = clamp(i0 + 1, ivec2(0), hi);
    vec4 c00 = texelFetch(image_source, ivec2(a.x, a.y), 0);
    vec4 c10 = texelFetch(image_source, ivec2(b.x, a.y), 0);
    vec4 c01 = texelFetch(image_source, ivec2(a.x, b.y), 0);
    vec4 c11 = texelFetch(image_source, ivec2(b.x, b.y), 0);
    precise vec4 h0 = (1.0 - fr.x) * c00 + fr.x * c10;
    precise vec4 h1 = (1.0 - fr.x) * c01 + fr.x * c11;
    precise vec4 v = (1.0 - fr.y) * h0 + fr.y * h1;
    return v;
}
