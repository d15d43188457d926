"""Reuse across frames: the indirect light of the previous frame's samples, offered to the next frame's.

A scene sample's cost is mostly its indirect light (ambient occlusion or the diffuse bounce: tens of rays),
which does not depend on the view. :class:`FrameReuse` keeps, per output pixel, a record of the sample
taken there (``gpu_shaders/scene_sampler.glsl``: the indirect light, the point and surface that traced it,
its age) for two frames: the one being rendered writes its records, the previous one's are read. A new
sample reprojects its surface point into the previous frame and takes the nearest record on the same
surface near that point instead of tracing; the direct light, the specular and every cheap channel are
computed afresh, so shadows of lights, highlights and textures stay exact. The pyramid's decisions are
its own, as in a frame rendered from scratch.

What bounds the error:

- a record is tied to the point that traced it (a value passed on keeps that point), so it is never used
  more than ``REUSE_RADIUS_PX`` pixels (of the new frame) from where it was traced;
- blocks of pixels take turns to trace afresh (one frame in ``period``), and no value is passed on more
  than ``max_age`` frames;
- what changed is given as boxes (:func:`changed_boxes`: the moved objects' old and new bounds, grown by a
  margin for the occlusion or light they cast): no record inside one is used, and nothing inside one is
  taken. A change of the world drops every record (:meth:`FrameReuse.drop`), and so does a change of
  lights or materials with the diffuse bounce.

The caller decides what a frame is: :meth:`begin` (the pyramid's stepper calls it through the sampler for
each render) turns the last render's records into the previous frame's. The naive render and the
target-spp solver's counting renders neither read nor write records.
"""

from __future__ import annotations

import numpy as np

VALUE_IMAGE_UNIT, POINT_IMAGE_UNIT, NORMAL_IMAGE_UNIT = 11, 12, 13  # image units the samples write records to
VALUE_TEXTURE_UNIT, POINT_TEXTURE_UNIT, NORMAL_TEXTURE_UNIT = 2, 3, 4  # the previous frame's records (the
# sampler's own texture units)
MAX_BOXES = 8  # more changed boxes than this drop every record instead
MAX_AGE = 1 << 20  # ages count in float32: exact far beyond this
DEFINES = {
    # How far (in the new frame's pixels) a record may lie from the sample's position. 3 finds one for every
    # point of the coarse grid (spacing 4: at most 2.83 pixels from a point of the last one) wherever the
    # surface was seen, so only what was hidden, what changed and the refreshed blocks trace, in coherent
    # patches: with 2, a 5 degree orbit left about a quarter of the coarse grid to trace, scattered over
    # it, and a tile of lanes in which one traces costs as if all did (the coarse grid then took 73% of
    # its time from scratch). The records' offset adds error: through a camera move in the interior, E at
    # most 0.81% against 0.76% with 2 and 0.67% from scratch (bench animation). Blending the records within
    # the radius instead of taking the nearest was worse: the shared ray pattern's fine structure.
    "REUSE_RADIUS_PX": "3.0",
    "REUSE_PLANE": "0.25",  # and off its tangent plane, in pixel footprints
    "REUSE_NORMAL_COS": "0.98",  # and its normal from the sample's (11 degrees)
    "REUSE_WINDOW": 2,  # texels around the reprojected point searched (the coarse grid's spacing is 4)
    "REUSE_BLOCK": 32,  # pixels per side of the blocks that take turns to trace afresh (whole tiles of llvmpipe's
    # fragment and compute work: a block mixing lanes that trace with lanes that reuse costs as if all traced)
    "REUSE_MAX_BOXES": MAX_BOXES,
}
MODE_OFF, MODE_RECORD, MODE_REUSE = 0, 1, 2


def record_images(ctx, size) -> tuple:
    """Images of records of samples (scene_sampler.glsl) at ``size`` (w, h): rgba32f values (rgb the
    indirect light), rgba32ui points (xyz the float bits of the point that traced it, w its surface id) and
    rgba16f normals (xyz the shape normal there)."""
    size = (int(size[0]), int(size[1]))
    return ctx.texture(size, 4, dtype="f4"), ctx.texture(size, 4, dtype="u4"), ctx.texture(size, 4, dtype="f2")


def read_records(images) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The records of :func:`record_images`: (h, w, 4) float32 values, uint32 points and float16 normals."""
    w, h = images[0].size
    return tuple(np.frombuffer(tex.read(), dtype).reshape(h, w, 4).copy()
                 for tex, dtype in zip(images, (np.float32, np.uint32, np.float16), strict=True))


class FrameReuse:
    """The records of two frames on one GL context, for the scene samplers that render a sequence of views.

    ``period``: every block of pixels traces afresh one frame in ``period`` (0: never; 1: every frame, which
    reuses nothing); ``max_age``: no value is passed on more than that many frames (default ``2 * period``,
    at least 2; without a period, no limit but MAX_AGE).
    """

    def __init__(self, ctx, *, period: int = 8, max_age: int | None = None):
        if int(period) < 0:
            raise ValueError(f"period must be at least 0, got {period}")
        self.ctx = ctx
        self.period = int(period)
        if max_age is None:
            max_age = max(2, 2 * self.period) if self.period else MAX_AGE
        self.max_age = int(max_age)
        if self.max_age < 1:
            raise ValueError(f"max_age must be at least 1, got {max_age}")
        self._cur = self._prev = None  # (value, point, normal) textures: _records
        self._view_uniforms = None  # (origin bytes, uniforms) of the current render: _between_views
        self._size = None
        self._cur_view = None  # (camera, origin) of the records being written; None: nothing written
        self._prev_view = None
        self._boxes: list = []  # changed since the records being written (absolute world coordinates)
        self._prev_boxes: list = []
        self.phase = 0
        self.mode = MODE_OFF
        self.frames = 0  # renders begun that reuse (statistics for tests and benchmarks)

    def begin(self, camera, origin, size, reuse: bool = True) -> int:
        """A render of ``camera`` at ``size`` (w, h) begins, its points relative to ``origin``. With
        ``reuse`` the records written so far become the previous frame's and this render writes new ones;
        without, it does neither (a naive render). Returns the mode the samples run in."""
        if not reuse:
            self.mode = MODE_OFF
            return self.mode
        self._allocate(size)
        if self._cur_view is not None:
            self._prev, self._cur = self._cur, self._prev
            self._prev_view, self._prev_boxes = self._cur_view, self._boxes
        elif self._boxes:  # nothing written since: what changed still applies to the older records
            self._prev_boxes = self._prev_boxes + self._boxes
        self._boxes = []
        if len(self._prev_boxes) > MAX_BOXES:
            self._prev_view, self._prev_boxes = None, []
        self.ctx.framebuffer(color_attachments=[self._cur[0]]).clear(0.0, 0.0, 0.0, -1.0)
        self._cur_view = (camera, np.asarray(origin, np.float64).copy())
        self.phase += 1
        self._view_uniforms = None
        self.mode = MODE_REUSE if self._prev_view is not None else MODE_RECORD
        self.frames += self.mode == MODE_REUSE
        return self.mode

    def resume(self, mode: int):
        """A render begun earlier (in ``mode``) goes on after one that took no part (a naive render): only a
        render that takes part turns the records over, so the rest of it reads and writes the same ones."""
        self.mode = mode

    @property
    def boxes(self) -> int:
        """How many boxes of what changed the current render's samples avoid."""
        return len(self._prev_boxes) if self.mode == MODE_REUSE else 0

    def changed(self, boxes):
        """What changed since the records being written: ``boxes`` a list of (lo, hi) world-space corners,
        or None (everything: every record is dropped)."""
        if boxes is None:
            self.drop()
            return
        self._boxes.extend((np.asarray(lo, np.float64), np.asarray(hi, np.float64)) for lo, hi in boxes)
        if len(self._boxes) > MAX_BOXES:
            self.drop()

    def drop(self):
        """Forget every record (lights, materials or the world changed)."""
        self._cur_view = self._prev_view = None
        self._boxes, self._prev_boxes = [], []
        self._view_uniforms = None

    def _allocate(self, size):
        """The two frames' record images at ``size`` (made anew, holding nothing, when the size changed)."""
        size = (int(size[0]), int(size[1]))
        if size != self._size:
            self.release()
            self._cur, self._prev, self._size = self._records(size), self._records(size), size

    def _records(self, size):
        """One frame's record images: values, points, normals."""
        return record_images(self.ctx, size)

    def uniforms(self, origin) -> dict:
        """The samples' uniforms for a render whose points are relative to ``origin``. What depends on the
        two views (their projections, the boxes) is worked out once per render: a render binds its samples'
        program for every dispatch."""
        origin = np.asarray(origin, np.float64)
        out = {"reuse_mode": self.mode, "reuse_period": self.period, "reuse_phase": self.phase,
               "reuse_max_age": float(self.max_age), "reuse_value_in": VALUE_TEXTURE_UNIT,
               "reuse_point_in": POINT_TEXTURE_UNIT, "reuse_normal_in": NORMAL_TEXTURE_UNIT, "reuse_box_count": 0}
        if self.mode != MODE_REUSE:
            return out
        key = origin.tobytes()
        if self._view_uniforms is None or self._view_uniforms[0] != key:
            self._view_uniforms = (key, self._between_views(origin))
        out.update(self._view_uniforms[1])
        return out

    def _between_views(self, origin) -> dict:
        """The uniforms that relate the previous frame's view and records to this one's."""
        camera, prev_origin = self._prev_view
        clip = np.linalg.inv(camera.ray_matrix(origin, dtype=np.float64))
        boxes = self._prev_boxes
        lo = [tuple(float(v) for v in b[0] - origin) for b in boxes]
        hi = [tuple(float(v) for v in b[1] - origin) for b in boxes]
        pad = [(0.0, 0.0, 0.0)] * (MAX_BOXES - len(boxes))
        now = np.linalg.inv(self._cur_view[0].ray_matrix(origin, dtype=np.float64))
        return {"reuse_projection": tuple(clip.astype(np.float32).T.ravel().tolist()),
                "reuse_projection_now": tuple(now.astype(np.float32).T.ravel().tolist()),
                "reuse_frame_size": tuple(float(v) for v in camera.full_size),
                "reuse_window_origin": (float(camera.window[0]), float(camera.window[1])),
                "reuse_shift": tuple(float(v) for v in (prev_origin - origin)),
                "reuse_box_count": len(boxes), "reuse_box_lo": lo + pad, "reuse_box_hi": hi + pad}

    def bind(self, size):
        """Bind the images the samples write and the previous frame's records they read (made at ``size``
        when no render has begun yet: a naive render binds them too, reading and writing nothing, so that
        its program sees the same texture formats as the pyramid's)."""
        if self._size is None:
            self._allocate(size)
        self._cur[0].bind_to_image(VALUE_IMAGE_UNIT, read=False, write=True)
        self._cur[1].bind_to_image(POINT_IMAGE_UNIT, read=False, write=True)
        self._cur[2].bind_to_image(NORMAL_IMAGE_UNIT, read=False, write=True)
        self._prev[0].use(VALUE_TEXTURE_UNIT)
        self._prev[1].use(POINT_TEXTURE_UNIT)
        self._prev[2].use(NORMAL_TEXTURE_UNIT)

    def read(self, previous: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The records being written (or the previous frame's): (h, w, 4) float32 values, (h, w, 4) uint32
        points and (h, w, 4) float16 normals (tests)."""
        if self._size is None:
            raise RuntimeError("no render has begun with this reuse yet")
        return read_records(self._prev if previous else self._cur)

    def release(self):
        for pair in (self._cur, self._prev):
            for tex in pair or ():
                tex.release()
        self._cur = self._prev = self._size = None
        self.drop()


def changed_boxes(old, new, *, indirect: str = "diffuse", ao_distance: float = 0.0):
    """What changed between two exports of a scene (:class:`~pyramid.scene.data.SceneData`) for the indirect
    light of ``indirect`` ("ao" or "diffuse", samplers/scene.py) as world-space boxes: each moved or edited
    instance's bounds before and after, grown by ``ao_distance`` with "ao" (exact: an occlusion ray is no
    longer, so a point outside the grown box cannot meet the object), and with the bounce by the object's own
    largest extent (a heuristic: no distance bounds what a bounce brings back). None where more changed
    (every record is dropped): the instance list, the
    world, and with the diffuse bounce the lights, materials and images (what the bounce brings back).
    Ambient occlusion sees none of those but the alpha of clipped materials, which lets its rays through."""
    if old is None or new is None or len(old.instance_mesh) != len(new.instance_mesh):
        return None
    if not np.array_equal(old.instance_mesh, new.instance_mesh) or len(old.meshes) != len(new.meshes):
        return None
    if not _same_world(old.world, new.world):
        return None
    ao = indirect == "ao"
    if (not ao or old.features()["alpha"] or new.features()["alpha"]) and not _same_shading(old, new, lights=not ao):
        return None
    boxes = []
    for k in range(len(new.instance_mesh)):
        mi = int(new.instance_mesh[k])
        a, b = old.meshes[mi], new.meshes[mi]
        same_mesh = a is b or (a.vertices.shape == b.vertices.shape and np.array_equal(a.vertices, b.vertices)
                               and np.array_equal(a.triangles, b.triangles))
        if same_mesh and np.array_equal(old.instance_matrix[k], new.instance_matrix[k]):
            continue
        for mesh, m in ((a, old.instance_matrix[k]), (b, new.instance_matrix[k])):
            box = _bounds(mesh.vertices, m)
            if box is None:
                return None
            lo, hi = box
            grow = float(ao_distance) if ao else float(np.max(hi - lo))
            boxes.append((lo - grow, hi + grow))
    return boxes


def _bounds(vertices, matrix):
    v = np.asarray(vertices, np.float64).reshape(-1, 3)
    if len(v) == 0:
        return None
    m = np.asarray(matrix, np.float64)
    w = v @ m[:3, :3].T + m[:3, 3]
    if not np.isfinite(w).all():
        return None
    return w.min(axis=0), w.max(axis=0)


def _same_world(ow, nw) -> bool:
    return ow is nw or (tuple(ow.color) == tuple(nw.color) and ow.environment is nw.environment
                        and ow.projection == nw.projection and np.array_equal(ow.direction_matrix, nw.direction_matrix))


def _same_shading(old, new, *, lights: bool = True) -> bool:
    """Whether two exports shade alike: the same materials, images (by identity: an export hands back the
    pixels of images that did not change) and, with ``lights``, lights."""
    from ..scene.data import pack_lights, pack_materials

    if len(old.materials) != len(new.materials) or len(old.textures) != len(new.textures):
        return False
    if any(a.pixels is not b.pixels for a, b in zip(old.textures, new.textures, strict=True)):
        return False
    zero = np.zeros(3)  # (compared as bytes: the packed rows hold integers in float bits)
    if lights and (len(old.lights) != len(new.lights)
                   or pack_lights(old.lights, zero).tobytes() != pack_lights(new.lights, zero).tobytes()):
        return False
    return pack_materials(old.materials).tobytes() == pack_materials(new.materials).tobytes()
