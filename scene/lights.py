"""Blender lights into :class:`~pyramid.scene.data.Light`, with Blender's power units.

Cycles' conventions (also those of the glTF exporter's physical units): a point or spot light of power P
watts has radiant intensity P / (4 pi) W/sr (a spot is a point light masked by its cone, not a focused one);
a sun of strength S gives irradiance S W/m^2 on a surface facing it; an area light of power P emits
radiance P / (pi A) from one side of its area A (a Lambertian emitter). Object scale enlarges area lights.
"""

from __future__ import annotations

import math

import numpy as np

from .data import LIGHT_AREA_DISK, LIGHT_AREA_RECT, LIGHT_POINT, LIGHT_SPOT, LIGHT_SUN, Light


def export_light(light, matrix_world, name: str = "") -> Light | None:
    """One light datablock at ``matrix_world`` (4x4), or None for a light that emits nothing."""
    m = np.array(matrix_world, dtype=np.float64)
    if not np.isfinite(m).all():
        return None
    colour = np.array(light.color[:3], np.float64)
    energy = float(light.energy)
    pos = m[:3, 3].copy()
    z = m[:3, 2]
    zn = np.linalg.norm(z)
    direction = -z / zn if zn > 0 else np.array([0.0, 0.0, -1.0])
    kind = light.type
    if energy == 0.0 or not np.any(colour):
        return None
    if kind == "SUN":
        return Light(LIGHT_SUN, pos, direction, colour * float(light.energy),
                     radius=0.5 * float(light.angle), name=name)
    if kind in ("POINT", "SPOT"):
        lt = Light(LIGHT_POINT, pos, direction, colour * energy / (4.0 * math.pi),
                   radius=float(light.shadow_soft_size), name=name)
        if kind == "SPOT":
            lt.type = LIGHT_SPOT
            lt.spot_cos = math.cos(0.5 * float(light.spot_size))
            lt.spot_smooth = (1.0 - lt.spot_cos) * float(light.spot_blend)
        return lt
    if kind == "AREA":
        sx = float(light.size)
        sy = float(light.size_y) if light.shape in ("RECTANGLE", "ELLIPSE") else sx
        axis_u = m[:3, 0] * (0.5 * sx)
        axis_v = m[:3, 1] * (0.5 * sy)
        disk = light.shape in ("DISK", "ELLIPSE")
        area = np.linalg.norm(np.cross(axis_u, axis_v)) * (math.pi if disk else 4.0)
        if area <= 0.0:
            return None
        return Light(LIGHT_AREA_DISK if disk else LIGHT_AREA_RECT, pos, direction,
                     colour * energy / (math.pi * area), axis_u=axis_u, axis_v=axis_v, name=name)
    return None
