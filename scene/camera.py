"""The render camera and frame from Blender: :class:`~pyramid.scene.data.Camera`.

The projection is Blender's own ``Object.calc_matrix_camera`` (sensor size and fit, shift, focal length or
orthographic scale, clipping, pixel aspect), so rays match what Cycles and EEVEE see. The border window
follows Blender's render pipeline: ``border.min * size`` truncated to whole pixels.
"""

from __future__ import annotations

import numpy as np

from .data import Camera


class CameraError(ValueError):
    """A camera the engine cannot render from (none, panoramic, degenerate)."""


def frame_size(render) -> tuple[int, int]:
    """Full frame size in pixels: resolution times percentage, as Blender computes it."""
    pct = int(render.resolution_percentage)
    return max(1, int(render.resolution_x) * pct // 100), max(1, int(render.resolution_y) * pct // 100)


def border_window(render, width: int, height: int) -> tuple[int, int, int, int]:
    """(x0, y0, w, h) of the rendered region (the whole frame without a border)."""
    if not render.use_border:
        return 0, 0, width, height
    f = np.float32
    x0 = int(f(render.border_min_x) * f(width))
    x1 = int(f(render.border_max_x) * f(width))
    y0 = int(f(render.border_min_y) * f(height))
    y1 = int(f(render.border_max_y) * f(height))
    if x1 - x0 < 1 or y1 - y0 < 1:
        return 0, 0, width, height
    return x0, y0, x1 - x0, y1 - y0


# A border render traces its window grown by this many of the pyramid's coarsest spacings on each side (32
# pixels at the default 1/4 start) and keeps the border: everything that reads neighbours (the light filter,
# the levels' filters and metric, the reflection grid, the outlines' antialiasing) then sees what a full
# frame's pixel sees, so tiles of a frame rendered as borders join without a seam. Measured at 480x300 on
# the demo scenes (the default configuration and threshold): without the margin a border's pixels differ
# from the full frame's up to 21 pixels in from its edge (by up to 0.095); with 16 pixels up to 6 in; with
# 32 pixels by at most 4e-7 (float32 rounding of the camera rays).
BORDER_MARGIN_SPACINGS = 8


def margin_window(window, full_size, spacing: int) -> tuple[int, int, int, int]:
    """The window (x0, y0, w, h) a render of border ``window`` traces in a frame of ``full_size`` (W, H):
    grown by :data:`BORDER_MARGIN_SPACINGS` times ``spacing`` (the coarsest level's, in pixels) on each
    side, its origin moved down onto the frame's lattice of that spacing (so the pyramid's levels sample the
    same pixels as in the full frame), and clipped to the frame. The whole frame stays itself."""
    x0, y0, w, h = (int(v) for v in window)
    fw, fh = (int(v) for v in full_size)
    if (x0, y0, w, h) == (0, 0, fw, fh):
        return x0, y0, w, h
    spacing = max(1, int(spacing))
    m = BORDER_MARGIN_SPACINGS * spacing
    a0 = max(0, (x0 - m) // spacing * spacing)
    b0 = max(0, (y0 - m) // spacing * spacing)
    a1 = min(fw, x0 + w + m)
    b1 = min(fh, y0 + h + m)
    return a0, b0, a1 - a0, b1 - b0


NO_CAMERA = ("the scene has no active camera: add a camera and make it the scene camera "
             "(Scene Properties > Camera)")


def export_camera(depsgraph, width: int, height: int, window=None) -> Camera:
    """The scene camera of ``depsgraph`` for a ``width`` x ``height`` frame."""
    scene = depsgraph.scene_eval
    cam = scene.camera
    if cam is None:
        raise CameraError(NO_CAMERA)
    cam_eval = cam.evaluated_get(depsgraph) if not cam.is_evaluated else cam
    if cam_eval.type != "CAMERA":
        raise CameraError(f"the scene camera {cam.name!r} is a {cam_eval.type.lower()} object, not a camera; "
                          "this engine renders through camera objects only")
    data = cam_eval.data
    if data.type == "PANO":
        raise CameraError(f"camera {cam.name!r} is panoramic; the Pyramid engine renders perspective and "
                          "orthographic cameras")
    render = scene.render
    proj = np.array(cam_eval.calc_matrix_camera(depsgraph, x=width, y=height,
                                                scale_x=render.pixel_aspect_x, scale_y=render.pixel_aspect_y),
                    dtype=np.float64)
    world = np.array(cam_eval.matrix_world, dtype=np.float64)
    if not (np.isfinite(proj).all() and np.isfinite(world).all()):
        raise CameraError(f"camera {cam.name!r} has a non-finite transform or projection")
    # Blender's render ignores the camera object's scale (the view matrix is normalised).
    norms = np.linalg.norm(world[:3, :3], axis=0)
    if np.all(norms > 0):
        world[:3, :3] /= norms
    if abs(np.linalg.det(proj)) < 1e-300 or abs(np.linalg.det(world[:3, :3])) < 1e-300:
        raise CameraError(f"camera {cam.name!r} is degenerate (zero scale or zero clipping range)")
    return Camera(world, proj, data.type == "ORTHO", float(data.clip_start), float(data.clip_end),
                  (int(width), int(height)), tuple(window or (0, 0, width, height)))


def viewport_camera(view_matrix, window_matrix, width: int, height: int) -> Camera:
    """The camera of a 3D viewport region (bpy-free: plain 4x4 matrices in, :class:`Camera` out).

    Parameters
    ----------
    view_matrix, window_matrix : array-like (4, 4)
        ``RegionView3D.view_matrix`` (world to view) and ``RegionView3D.window_matrix`` (view to clip).
        Blender's window matrix already covers the three kinds of viewport view: perspective, orthographic
        (its clipping range is centred on the view, so geometry behind the pivot shows), and looking through
        the scene camera (camera zoom and offset included, the frame around the camera border too).
    width, height : int
        Pixels of the image rendered for the region (the region size divided by the viewport pixel size:
        the projection covers the whole region whatever the resolution).

    Returns
    -------
    Camera
        ``ortho`` and the clipping distances are read back from the window matrix.
    """
    view = np.array(view_matrix, dtype=np.float64)
    proj = np.array(window_matrix, dtype=np.float64)
    if view.shape != (4, 4) or proj.shape != (4, 4):
        raise CameraError(f"viewport matrices must be 4x4, got {view.shape} and {proj.shape}")
    if width < 1 or height < 1:
        raise CameraError(f"the viewport image is {width}x{height} pixels; it needs at least 1x1")
    if not (np.isfinite(view).all() and np.isfinite(proj).all()):
        raise CameraError("the viewport has a non-finite view or projection matrix")
    if abs(np.linalg.det(view[:3, :3])) < 1e-300 or abs(np.linalg.det(proj)) < 1e-300:
        raise CameraError("the viewport's view or projection is degenerate")
    world = np.linalg.inv(view)
    norms = np.linalg.norm(world[:3, :3], axis=0)
    world[:3, :3] /= norms  # as for scene cameras: rays come from the unscaled view
    ortho = abs(proj[3, 3] - 1.0) < 1e-9 and abs(proj[3, 2]) < 1e-12
    a, b = proj[2, 2], proj[2, 3]
    if ortho:
        clip_start, clip_end = (b + 1.0) / a, (b - 1.0) / a
    else:
        clip_start, clip_end = b / (a - 1.0), b / (a + 1.0)
    return Camera(world, proj, bool(ortho), float(clip_start), float(clip_end), (int(width), int(height)),
                  (0, 0, int(width), int(height)))
