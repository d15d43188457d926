"""Blender user interface of the extension: the scene settings and the Render Properties > Pyramid panel."""
