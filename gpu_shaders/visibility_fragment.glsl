#version 430
// Visibility raster: which (instance, triangle) is nearest at each pixel centre. gl_PrimitiveID counts the
// triangles of the draw from 0 for every instance, and the index buffer keeps the mesh's triangle order,
// so it is the triangle's index in its mesh (what the BVH calls the original index). Stored as floats
// (exact below 2^24, which gpu/raster.py checks), so that clearing the target to 0 is well defined.
flat in int v_instance;
layout(location = 0) out vec2 visibility;  // (instance + 1, triangle); (0, 0) where nothing was drawn

void main() {
    visibility = vec2(float(v_instance + 1), float(gl_PrimitiveID));
}
