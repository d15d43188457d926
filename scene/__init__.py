"""The scene side: the one place that reads Blender data (export, materials, lights, camera) into the plain
structures of ``scene/data.py``, and the built-in demo scenes (``scene/demo.py``)."""
