"""bpy-free, GL-free core: configurations, level geometry, metrics, the numpy reference pyramid, the
target-spp solver and error measures."""
