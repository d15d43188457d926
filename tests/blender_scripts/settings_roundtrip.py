"""Set the Pyramid settings, save the .blend (argv[1]), load an empty file, open it again: report them."""

import sys

import _common

bpy = _common.start()
values = {"naive": True, "preset": "paper", "start": "8", "metric": "P5", "stencil": "12", "mode": "target_spp",
          "threshold": 0.125, "target_spp": 0.42, "indirect": "diffuse", "indirect_samples": 24,
          "light_samples": 3, "ao_distance": 0.75, "sample_pattern": "shared",
          "viewport_sample_pattern": "per_pixel", "shadows": False,
          "error_pass": True}
for k, v in values.items():
    setattr(bpy.context.scene.pyramid, k, v)
bpy.ops.wm.save_as_mainfile(filepath=sys.argv[1])
bpy.ops.wm.read_homefile(use_empty=True)
fresh = {k: getattr(bpy.context.scene.pyramid, k) for k in values}
bpy.ops.wm.open_mainfile(filepath=sys.argv[1])
loaded = {k: getattr(bpy.context.scene.pyramid, k) for k in values}
_common.report({"set": values, "fresh": fresh, "loaded": loaded})
