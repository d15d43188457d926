#version 430
// Indirect dispatch arguments for the sample pass of one level: ceil(count / 64) work groups.
layout(local_size_x = 1) in;
layout(std430, binding = 0) readonly buffer Counters { uint counts[]; };
layout(std430, binding = 2) writeonly buffer Args { uint args[]; };
uniform int level_index;

void main() {
    uint n = counts[level_index];
    args[3 * level_index + 0] = (n + 63u) / 64u;
    args[3 * level_index + 1] = 1u;
    args[3 * level_index + 2] = 1u;
}
