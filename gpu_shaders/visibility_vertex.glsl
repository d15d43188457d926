#version 430
// Visibility raster (gpu/raster.py): a mesh's vertices through each of its instances' clip-from-local
// matrix (camera-relative, composed in float64 on the CPU), drawn instanced.
in vec3 position;
in vec4 clip_row0;  // per instance: the rows of clip_from_local
in vec4 clip_row1;
in vec4 clip_row2;
in vec4 clip_row3;
in int instance_index;  // per instance: its index in the scene (SceneGeometry order)
flat out int v_instance;

void main() {
    vec4 p = vec4(position, 1.0);
    gl_Position = vec4(dot(clip_row0, p), dot(clip_row1, p), dot(clip_row2, p), dot(clip_row3, p));
    v_instance = instance_index;
}
