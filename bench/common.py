"""What every benchmark shares: the --json/--report options, atomic writes, a progress bar, the GL
renderer string, timing. Reports follow ../shared/docs/benchmarks.md: speed as ratios against the naive
renderer measured in the same run, every speed figure beside its error."""

from __future__ import annotations

import csv
import json
import math
import os
import sys
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np

DEMO_SCENES = ("interior", "outdoor", "highpoly")  # scene/demo.py's SCENES (that module imports bpy)


def scene_names(arg: str) -> tuple:
    """A ``--scene`` argument (a demo scene's name, or ``all``) as the names to run."""
    names = DEMO_SCENES if arg == "all" else (arg,)
    for n in names:
        if n not in DEMO_SCENES:
            raise SystemExit(f"unknown scene {n!r}: use one of {', '.join(DEMO_SCENES)} or all")
    return names


def add_output_arguments(parser):
    parser.add_argument("--json", metavar="PATH", help="write the results as JSON to PATH")
    parser.add_argument("--report", metavar="DIR", help="write a Markdown report with CSV tables and PNG plots")


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextmanager
def atomic_path(path):
    """A temporary path beside ``path`` to write to; it replaces ``path`` when the block ends without an
    error (so a result appears whole or not at all) and is removed otherwise. The file gets the usual
    permissions (mkstemp alone would leave it readable by its owner only)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=path.suffix or ".tmp")
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write(path, data: bytes | str):
    """Write a file so that it appears whole or not at all (no half-written results)."""
    with atomic_path(path) as tmp:
        if isinstance(data, bytes):
            tmp.write_bytes(data)
        else:
            tmp.write_text(data)


def write_png(path, pixels):
    """An 8-bit PNG of ``pixels`` ((h, w) or (h, w, c) uint8, top row first), written atomically. With 2 or 4
    channels the last is alpha, straight (not premultiplied) as PNG stores it: ``core.imageio.write_png``,
    which also takes a 2-D array."""
    from ..core.imageio import write_png as write

    pixels = np.asarray(pixels)
    if pixels.dtype != np.uint8 or pixels.ndim not in (2, 3):
        raise ValueError(f"write_png takes (h, w) or (h, w, c) uint8 pixels, not {pixels.dtype} {pixels.shape}")
    write(path, pixels.reshape(*pixels.shape[:2], -1))


def _clean(obj):
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else (None if math.isnan(obj) else ("inf" if obj > 0 else "-inf"))
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if hasattr(obj, "item"):  # numpy scalars
        return _clean(obj.item())
    return obj


def write_json(path, payload: dict):
    atomic_write(path, json.dumps(_clean(payload), indent=2) + "\n")


def write_csv(path, rows: list[dict]):
    if not rows:
        atomic_write(path, "")
        return
    keys = list(rows[0].keys())
    for r in rows[1:]:
        keys += [k for k in r if k not in keys]
    from io import StringIO

    buf = StringIO()
    w = csv.DictWriter(buf, fieldnames=keys)
    w.writeheader()
    for r in rows:
        w.writerow({k: _fmt_csv(r.get(k)) for k in keys})
    atomic_write(path, buf.getvalue())


def _fmt_csv(v):
    if isinstance(v, float):
        return f"{v:.6g}"
    return v


def save_figure(fig, path):
    """Save a matplotlib figure as PNG atomically."""
    from io import BytesIO

    buf = BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    atomic_write(path, buf.getvalue())


def pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def gl_renderer() -> str:
    from ..gpu.context import GLUnavailable, renderer_name

    try:
        return renderer_name()
    except GLUnavailable as exc:
        return f"unavailable ({exc})"


def markdown_table(rows: list[dict], columns: list[tuple[str, str, str]]) -> str:
    """Rows as a Markdown table; columns are (key, header, format) with format like '.2f' or ''; None is
    "n/a" (a figure that was not reached, such as a render that did not converge within its limit)."""
    head = "| " + " | ".join(h for _, h, _ in columns) + " |"
    sep = "|" + "|".join("---" for _ in columns) + "|"
    lines = [head, sep]
    for r in rows:
        cells = []
        for key, _, fmt in columns:
            v = r.get(key, "")
            if v is None:
                cells.append("n/a")
            elif isinstance(v, float) and fmt:
                cells.append(format(v, fmt) if math.isfinite(v) else str(v))
            else:
                cells.append(str(v))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


class Progress:
    """A progress bar on stderr (a line per update when stderr is not a terminal)."""

    def __init__(self, total: int, label: str):
        self.total = max(int(total), 1)
        self.label = label
        self.done = 0
        self.t0 = time.perf_counter()
        self.tty = sys.stderr.isatty()
        self._last = 0.0

    def step(self, note: str = "", n: int = 1):
        self.done += n
        now = time.perf_counter()
        if not self.tty and now - self._last < 2.0 and self.done < self.total:
            return
        self._last = now
        frac = self.done / self.total
        eta = (now - self.t0) / frac * (1 - frac) if frac > 0 else 0
        bar = "#" * int(30 * frac)
        line = f"{self.label} [{bar:<30}] {self.done}/{self.total} eta {eta:4.0f}s {note}"
        if self.tty:
            sys.stderr.write("\r" + line[:150].ljust(150))
            if self.done >= self.total:
                sys.stderr.write("\n")
        else:
            sys.stderr.write(line + "\n")
        sys.stderr.flush()


def centre_point(depth, eye, forward) -> tuple:
    """The world point at the image centre and its distance: the median camera-plane depth of the 5x5
    pixels there (a sampler's Depth pass, ``read_aux``; 5 where they show no surface) along the camera's
    unit ``forward`` from ``eye``."""
    h, w = depth.shape
    d = depth[h // 2 - 2: h // 2 + 3, w // 2 - 2: w // 2 + 3]
    d = d[d < 1e9]
    dist = float(np.median(d)) if d.size else 5.0
    forward = np.asarray(forward, np.float64)
    return np.asarray(eye, np.float64) + dist * forward / np.linalg.norm(forward), dist


def timed(fn, repeats: int = 1):
    """(result of the last call, best wall time in ms over ``repeats`` calls)."""
    best = math.inf
    out = None
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, (time.perf_counter() - t0) * 1000.0)
    return out, best


def timed_cpu(fn, repeats: int = 1):
    """(result of the last call, best wall time in ms, CPU ms of this process during that best call). CPU
    time counts every thread of the process, llvmpipe's too, so it is what the work itself cost whatever
    other processes on a shared machine were doing, and cpu / wall says how many cores it got."""
    best, cpu = math.inf, math.inf
    out = None
    for _ in range(max(1, repeats)):
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        wall = time.perf_counter() - t0
        if wall < best:
            best, cpu = wall, time.process_time() - c0
    return out, best * 1000.0, cpu * 1000.0


class _TimedPass:
    """A compiled pass of a GPU pyramid that times each of its draws / dispatches (ctx.finish() before and
    after: measurement only, it serialises the GL work)."""

    def __init__(self, name, inner, ctx, acc):
        self._name, self._inner, self._ctx, self._acc = name, inner, ctx, acc

    def _timed(self, fn, *a, **k):
        self._ctx.finish()
        t0 = time.perf_counter()
        out = fn(*a, **k)
        self._ctx.finish()
        self._acc[self._name] = self._acc.get(self._name, 0.0) + (time.perf_counter() - t0) * 1000.0
        return out

    def __getattr__(self, key):
        value = getattr(self._inner, key)
        if key in ("run", "run_indirect", "draw"):
            return lambda *a, **k: self._timed(value, *a, **k)
        return value

    def __getitem__(self, key):
        return self._inner[key]


def time_passes(pyramid, acc: dict) -> dict:
    """Every compiled pass of ``pyramid`` (a ``GPUPyramid``: its attributes ``p_*``) from now on timed alone
    into ``acc`` ({pass name: ms summed over its draws and dispatches}, a pass's ``_stored`` variant under
    the pass's name); returns the passes it replaced."""
    saved = {key: value for key, value in vars(pyramid).items() if key.startswith("p_") and value is not None}
    for key, value in saved.items():
        setattr(pyramid, key, _TimedPass(key[2:].removesuffix("_stored"), value, pyramid.ctx, acc))
    return saved


def pass_times(pyramid, render):
    """Run ``render()`` with every compiled pass of ``pyramid`` timed alone (:func:`time_passes`): (what
    ``render`` returned, {pass name: ms summed over its draws and dispatches})."""
    acc: dict = {}
    saved = time_passes(pyramid, acc)
    try:
        out = render()
    finally:
        for key, value in saved.items():
            setattr(pyramid, key, value)
    return out, acc


@contextmanager
def registered_extension():
    """The extension registered in this process's ``bpy`` for the block (the demo scenes get
    ``scene.pyramid``), and unregistered after it: a registration left at exit hangs Blender's shutdown."""
    import pyramid as extension

    extension.register()
    try:
        yield
    finally:
        extension.unregister()
