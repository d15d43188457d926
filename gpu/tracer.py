"""The scene BVH on the GPU: uploads a :class:`~pyramid.core.bvh.SceneBVH` and traces rays.

The scene shader of the engine includes ``gpu_shaders/bvh_traverse.glsl`` (``trace_closest``,
``trace_any``, ``hit_geometric_normal``, ``instance_mesh``, ``mesh_triangle_base``,
``offset_ray_origin``), compiles it with :attr:`GPUTracer.glsl_defines` and calls :meth:`GPUTracer.bind`
before dispatching. :meth:`GPUTracer.trace` and :meth:`GPUTracer.occluded` run
``gpu_shaders/trace_rays.glsl`` over a buffer of rays, for tests and benchmarks.

Bindings (the pyramid owns SSBOs 0-2 and image units 0-7; SSBO 3 stays free):

=============  ====================  =================================================
SSBO 4         instances             ``SceneBVH.instances`` (INSTANCE_VEC4 vec4 per instance)
SSBO 5         meshes                ``SceneBVH.meshes`` (ivec4 per mesh)
SSBO 6         triangle index        ``SceneBVH.triangle_index`` (int per triangle)
SSBO 7-9       (reserved)
image unit 8   records               ``SceneBVH.records`` as an rgba32f image2D, read-only
=============  ====================  =================================================

The records (nodes, leaves, instances) are an image rather than an SSBO because on Mesa's llvmpipe an
``imageLoad`` of a vec4 costs about a third of an SSBO load (measured: 7 vec4 in 14-20 ns against
43-54 ns per invocation), and the traversal is bound by those loads.
"""

from __future__ import annotations

import time

import numpy as np

from ..core.bvh import INSTANCE_VEC4, RECORD_VEC4, RECORDS_PER_ROW, RECORDS_PER_ROW_LOG2, ROBUST_SCALE, SceneBVH
from .context import check_error, get_context
from .shaders import cached_compute

BINDINGS = {"instances": 4, "meshes": 5, "triangle_index": 6}
RECORD_IMAGE_UNIT = 8
LOCAL_SIZE = 64
MODE_CLOSEST, MODE_ANY, MODE_SURFACE, MODE_OFFSET = 0, 1, 2, 3
"""trace_rays.glsl TRACE_MODE values."""
OUT_BYTES = {MODE_CLOSEST: 32, MODE_ANY: 4, MODE_SURFACE: 48, MODE_OFFSET: 16}
MAX_GROUPS = 65535


def _as_bytes(a: np.ndarray) -> bytes:
    b = np.ascontiguousarray(a).tobytes()
    return b if b else bytes(16)  # GL buffers cannot be empty


class GPUTracer:
    """A scene BVH in GPU buffers.

    Parameters
    ----------
    scene_bvh : SceneBVH
        From :func:`pyramid.core.bvh.build_scene_bvh`.
    ctx
        A moderngl context; the process's headless context by default.
    """

    def __init__(self, scene_bvh: SceneBVH, ctx=None):
        if not isinstance(scene_bvh, SceneBVH):
            raise ValueError(f"GPUTracer takes a SceneBVH, not a {type(scene_bvh).__name__}")
        self.ctx = ctx or get_context()
        self.scene = scene_bvh
        self._buffers: dict[str, object] = {}
        self._upload_all()

    # ------------------------------------------------------------------------------------------
    def _upload_all(self):
        s = self.scene
        for name in BINDINGS:
            old = self._buffers.pop(name, None)
            if old is not None:
                old.release()
            self._buffers[name] = self.ctx.buffer(_as_bytes(getattr(s, name)))
        old = self._buffers.pop("records", None)
        if old is not None:
            old.release()
        rows = max(1, -(-len(s.records) // RECORDS_PER_ROW))
        tex = self.ctx.texture((RECORDS_PER_ROW * RECORD_VEC4, rows), 4, self._record_rows(0, rows), dtype="f4")
        self._buffers["records"] = tex
        self._version = s.geometry_version
        self._stack_size = s.stack_size
        check_error(self.ctx, "uploading the scene BVH")

    def _record_rows(self, first: int, count: int) -> bytes:
        """Rows ``first .. first + count`` of the record image, zero-padded past the last record."""
        recs = self.scene.records[first * RECORDS_PER_ROW:(first + count) * RECORDS_PER_ROW]
        out = np.zeros((count * RECORDS_PER_ROW, RECORD_VEC4, 4), np.float32)
        out[:len(recs)] = recs
        return out.tobytes()

    @property
    def glsl_defines(self) -> dict:
        """``#define`` s for a shader that includes ``bvh_traverse.glsl``."""
        return {
            "BVH_STACK_SIZE": self._stack_size,
            "BVH_RECORD_VEC4": RECORD_VEC4,
            "BVH_INSTANCE_VEC4": INSTANCE_VEC4,
            "BVH_RECORD_IMAGE_UNIT": RECORD_IMAGE_UNIT,
            "BVH_RECORDS_PER_ROW_LOG2": RECORDS_PER_ROW_LOG2,
            "BVH_INSTANCE_BINDING": BINDINGS["instances"],
            "BVH_MESH_BINDING": BINDINGS["meshes"],
            "BVH_TRIANGLE_INDEX_BINDING": BINDINGS["triangle_index"],
            "BVH_ROBUST_SCALE": repr(ROBUST_SCALE),
            "BVH_SINGLE_INSTANCE": int(self.scene.instance_count == 1),
        }

    def bind(self):
        """Bind the BVH: SSBOs 4-6 and image unit 8 (see the module docstring)."""
        for name, binding in BINDINGS.items():
            self._buffers[name].bind_to_storage_buffer(binding)
        self._buffers["records"].bind_to_image(RECORD_IMAGE_UNIT, read=True, write=False)

    def update_instances(self, instance_matrix, origin=None) -> bool:
        """New instance matrices (an animation frame): rebuild the TLAS and re-upload what changed.

        Returns
        -------
        bool
            True when :attr:`glsl_defines` changed (the stack grew): shaders that include the
            traversal must be recompiled with the new defines.
        """
        s = self.scene
        s.update_instances(instance_matrix, origin)
        old_stack = self._stack_size
        if s.geometry_version != self._version:
            self._upload_all()
        else:
            rows = -(-s.head_records // RECORDS_PER_ROW)
            self._buffers["records"].write(self._record_rows(0, rows),
                                           viewport=(0, 0, RECORDS_PER_ROW * RECORD_VEC4, rows))
            self._buffers["instances"].write(_as_bytes(s.instances))
            self._stack_size = max(self._stack_size, s.stack_size)
        return self._stack_size != old_stack

    def release(self):
        for b in self._buffers.values():
            b.release()
        self._buffers.clear()

    # ------------------------------------------------------------------------------------------
    def _rays(self, origins, directions, tmin, tmax, relative: bool = False) -> tuple[np.ndarray, int]:
        o = np.asarray(origins, dtype=np.float64)
        d = np.asarray(directions, dtype=np.float64)
        if o.ndim != 2 or o.shape[1] != 3 or d.shape != o.shape:
            raise ValueError(f"origins and directions must both have shape (N, 3); got {o.shape} and {d.shape}")
        n = len(o)
        rays = np.empty((n, 2, 4), np.float32)
        rays[:, 0, :3] = o if relative else o - self.scene.origin  # camera-relative, in float64 first
        rays[:, 1, :3] = d
        rays[:, 0, 3] = np.broadcast_to(np.asarray(tmin, np.float64), (n,))
        rays[:, 1, 3] = np.broadcast_to(np.asarray(tmax, np.float64), (n,))
        if not np.isfinite(rays[:, :, :3]).all():
            raise ValueError("ray origins and directions must be finite")
        return rays, n

    def upload_rays(self, origins, directions, tmin=0.0, tmax=np.inf, relative=False) -> dict:
        """Rays into a GPU buffer for :meth:`dispatch` (benchmarks time the dispatch alone).

        ``origins`` are world positions (float64 is fine: they are made camera-relative first), or already
        camera-relative with ``relative``."""
        rays, n = self._rays(origins, directions, tmin, tmax, relative)
        return {"rays": self.ctx.buffer(_as_bytes(rays)), "count": n, "out": {}}

    def dispatch(self, batch: dict, *, any_hit: bool = False, mode: int | None = None) -> float:
        """Trace an uploaded batch (closest hits, or any hit); returns the wall time in ms from the
        dispatch to ``ctx.finish()``. ``mode`` selects another ``trace_rays.glsl`` TRACE_MODE."""
        n = batch["count"]
        mode = (MODE_ANY if any_hit else MODE_CLOSEST) if mode is None else mode
        out = batch["out"].get(mode)
        if out is None:
            out = batch["out"][mode] = self.ctx.buffer(reserve=max(16, n * OUT_BYTES[mode]))
        prog = cached_compute(self.ctx, "trace_rays.glsl", {**self.glsl_defines, "TRACE_MODE": mode})
        self.bind()
        batch["rays"].bind_to_storage_buffer(0)
        out.bind_to_storage_buffer(1)
        prog["ray_count"].value = n
        per = LOCAL_SIZE * MAX_GROUPS
        t0 = time.perf_counter()
        for start in range(0, n, per):
            prog["ray_offset"].value = start
            prog.run(group_x=(min(per, n - start) + LOCAL_SIZE - 1) // LOCAL_SIZE)
        self.ctx.finish()
        ms = (time.perf_counter() - t0) * 1000.0
        check_error(self.ctx, "tracing rays")
        return ms

    def read(self, batch: dict, *, any_hit: bool = False, mode: int | None = None):
        """Results of the last :meth:`dispatch` of ``batch`` in that mode (see :meth:`trace`)."""
        n = batch["count"]
        mode = (MODE_ANY if any_hit else MODE_CLOSEST) if mode is None else mode
        raw = np.frombuffer(batch["out"][mode].read(size=max(4, OUT_BYTES[mode] * n)), np.float32)
        if mode == MODE_ANY:
            return raw[:n].view(np.int32) != 0
        if mode == MODE_OFFSET:
            return raw[:4 * n].reshape(n, 4)[:, :3].copy()
        per = OUT_BYTES[mode] // 4
        raw = raw[:per * n].reshape(n, per)
        out = {
            "t": raw[:, 0].copy(),
            "instance": raw[:, 3].copy().view(np.int32),
            "primitive": raw[:, 4].copy().view(np.int32),
            "u": raw[:, 1].copy(),
            "v": raw[:, 2].copy(),
        }
        if mode == MODE_SURFACE:
            out["mesh"] = raw[:, 5].copy().view(np.int32)
            out["attribute"] = raw[:, 6].copy().view(np.int32)
            out["normal"] = raw[:, 8:11].copy()
        return out

    @staticmethod
    def release_batch(batch: dict):
        batch["rays"].release()
        for buf in batch["out"].values():
            buf.release()
        batch["out"] = {}

    def _run(self, origins, directions, tmin, tmax, mode, relative=False):
        batch = self.upload_rays(origins, directions, tmin, tmax, relative)
        try:
            if batch["count"] == 0:
                return None
            self.dispatch(batch, mode=mode)
            return self.read(batch, mode=mode)
        finally:
            self.release_batch(batch)

    # ------------------------------------------------------------------------------------------
    def trace(self, origins, directions, tmin=0.0, tmax=np.inf, *, surface: bool = False) -> dict:
        """Closest hits of a batch of rays.

        Parameters
        ----------
        origins : (N, 3) array_like of float
            World-space ray origins (made camera-relative in float64).
        directions : (N, 3) array_like of float
            Ray directions (any length; t is in units of it).
        tmin, tmax : float or (N,) array_like
            Accepted open interval of t.
        surface : bool
            Also return what a shader reads at the hit through ``bvh_traverse.glsl``: ``mesh``
            (``instance_mesh``), ``attribute`` (``mesh_triangle_base(mesh) + primitive``) and ``normal``
            (``hit_geometric_normal``, (N, 3); zero on a miss).

        Returns
        -------
        dict of numpy arrays
            ``t`` (float32, inf on a miss), ``instance`` (int32, -1 on a miss), ``primitive`` (int32,
            the original triangle index within the instance's mesh, -1 on a miss), ``u``, ``v``
            (float32 barycentrics of the triangle's second and third vertex).
        """
        out = self._run(origins, directions, tmin, tmax, MODE_SURFACE if surface else MODE_CLOSEST)
        if out is None:
            out = {k: np.zeros(0, np.float32 if k in "tuv" else np.int32) for k in ("t", "instance", "primitive",
                                                                                  "u", "v")}
            if surface:
                out.update(mesh=np.zeros(0, np.int32), attribute=np.zeros(0, np.int32), normal=np.zeros((0, 3)))
        return out

    def occluded(self, origins, directions, tmax, tmin=0.0) -> np.ndarray:
        """Whether anything lies on each ray between ``tmin`` and ``tmax`` (shadow / AO rays).

        Returns
        -------
        (N,) bool array
        """
        out = self._run(origins, directions, tmin, tmax, MODE_ANY)
        return np.zeros(0, bool) if out is None else out

    def offset_ray_origin(self, points, normals) -> np.ndarray:
        """``offset_ray_origin(p, n)`` of ``bvh_traverse.glsl`` on the GPU, for camera-relative points
        (tests compare it with :func:`pyramid.core.bvh.offset_ray_origin`)."""
        out = self._run(points, normals, 0.0, 0.0, MODE_OFFSET, relative=True)
        return np.zeros((0, 3), np.float32) if out is None else out
