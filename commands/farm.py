"""Render farm job bundles: a .blend file's frames rendered with the Pyramid engine by Open Job Description workers.

    bin/pyramid farm bundle FILE.blend --frames 1-240 [--chunk 10] --out DIR [--output DIR] [--config SPEC]
                            [--naive] [--threshold T | --target-spp S] [--indirect ...] [--samples N]
                            [--blender PATH] [--name NAME]

writes an Open Job Description job bundle (the layout ``deadline bundle submit`` and ``openjd run`` read):

    DIR/template.yaml            farm/template.yaml as it is: one environment, one step of frame chunks
    DIR/parameter_values.json    this job's values (the scene, frames, chunk size, Pyramid settings, ...)
    DIR/extension/pyramid.zip    the extension, built from this checkout
    DIR/scripts/pyramid_worker.py  farm/pyramid_worker.py, the worker side that runs inside Blender

On the worker the job environment finds Blender (4.2 or later), installs the zip into a Blender user folder
once per session (``blender --command extension install-file -r user_default -e``) and checks that the
extension imports and makes its headless GL context; each task then renders its chunk with ``blender -b FILE
-E PYRAMID -o PATTERN -s START -e END -a`` as multilayer OpenEXR with every pass. The scene file is referenced
where it is (a job attachment for Deadline Cloud), not copied. Frames are rendered independently of the
chunking: a frame's image does not depend on the chunk it is in or on the frames rendered before it.
"""

from __future__ import annotations

import json
import re
import shlex
import shutil
import sys
import tempfile
from pathlib import Path

COMMAND_NAME = "farm"
ROOT = Path(__file__).resolve().parents[1]
FARM = ROOT / "farm"
TEMPLATE = FARM / "template.yaml"
WORKER = FARM / "pyramid_worker.py"
BUNDLE_ZIP = "extension/pyramid.zip"  # the template's ExtensionZip default
BUNDLE_WORKER = "scripts/pyramid_worker.py"  # the template's WorkerScript default
PARAMETER_VALUES = "parameter_values.json"
MAX_CHUNK = 150  # Deadline Cloud's most values per chunk (the template's ChunkSize maxValue)
_FRAMES = re.compile(r"^\s*(\d+)\s*(?:-\s*(\d+)\s*)?$")


def add_arguments(parser):
    from .render import add_settings_arguments

    sub = parser.add_subparsers(dest="farm_command", required=True)
    b = sub.add_parser("bundle", help="write an Open Job Description job bundle that renders a .blend's frames")
    b.add_argument("blend", metavar="FILE.blend", help="the scene to render (referenced, not copied)")
    b.add_argument("--frames", required=True, help="frames to render: FIRST-LAST, or one frame")
    b.add_argument("--chunk", type=int, default=10,
                   help=f"consecutive frames per task, 1 to {MAX_CHUNK} (default 10)")
    b.add_argument("--out", required=True, metavar="DIR", help="the bundle folder to write")
    b.add_argument("--output", metavar="DIR", default=None,
                   help="where the workers write the frames (default: output/ in the bundle, which Deadline "
                        "Cloud's job attachments bring back there)")
    b.add_argument("--pattern", default="frame_####",
                   help="frame file name without extension; #s become the frame number (default frame_####)")
    b.add_argument("--name", default=None, help="the job's name (default: Pyramid: FILE FRAMES)")
    b.add_argument("--blender", default=None,
                   help="the Blender command on the workers (default: blender, found on PATH)")
    add_settings_arguments(b)
    b.add_argument("--offline", action="store_true",
                   help="build the extension zip without downloading: fail if a wheel is missing from .cache/wheels/")


def run(args) -> int:
    from .render import settings_from_args

    try:
        frames = parse_frames(args.frames)
        settings = settings_from_args(args)
        bundle = write_bundle(Path(args.blend), Path(args.out), frames=frames, chunk=args.chunk,
                              settings=settings, output=Path(args.output) if args.output else None,
                              pattern=args.pattern, name=args.name, blender=args.blender, offline=args.offline)
    except (RuntimeError, ValueError, OSError) as exc:
        print(f"farm bundle failed: {exc}", file=sys.stderr)
        return 1
    print(f"wrote the job bundle {bundle}")
    print(f"  submit to Deadline Cloud: deadline bundle submit {shlex.quote(str(bundle))}")
    print("  run it here:              " + shlex.join(["openjd", "run", str(bundle / "template.yaml"),
                                                       *openjd_parameter_args(bundle)]))
    return 0


def parse_frames(text: str) -> tuple[int, int]:
    """``"1-240"`` or ``"7"`` as (first, last), inclusive; ValueError with a sentence otherwise."""
    m = _FRAMES.match(text or "")
    if m is None:
        raise ValueError(f"--frames takes FIRST-LAST or one frame number (e.g. 1-240), not {text!r}")
    first = int(m[1])
    last = int(m[2]) if m[2] is not None else first
    if last < first:
        raise ValueError(f"--frames {text}: the last frame comes before the first")
    return first, last


def _check_chunk(chunk: int):
    if not 1 <= chunk <= MAX_CHUNK:
        raise ValueError(f"--chunk must be 1 to {MAX_CHUNK} frames per task, not {chunk}")


def write_bundle(blend: Path, out: Path, *, frames: tuple[int, int], chunk: int, settings: dict | None = None,
                 output: Path | None = None, pattern: str = "frame_####", name: str | None = None,
                 blender: str | None = None, offline: bool = False, extension_zip: Path | None = None) -> Path:
    """Write the job bundle for rendering ``frames`` (first, last) of ``blend`` into ``out``; return ``out``.

    ``settings`` are ``scene.pyramid`` values set on the worker before rendering; ``output`` the workers'
    output folder (None: the template's default, ``output/`` in the bundle); ``blender`` the workers' Blender
    command (None: ``blender``). ``extension_zip`` is copied as the bundle's extension (None: built from this
    checkout). Files of an earlier bundle in ``out`` are replaced; nothing else there is touched.
    """
    from ..bench.common import atomic_write

    blend = Path(blend).resolve()
    if blend.suffix != ".blend":
        raise ValueError(f"{blend} is not a .blend file")
    if not blend.is_file():
        raise ValueError(f"no such .blend file: {blend}")
    first, last = frames
    _check_chunk(chunk)
    if not pattern or "/" in pattern or "\\" in pattern:
        raise ValueError(f"--pattern is a file name without folders, not {pattern!r}")
    out = Path(out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    (out / "extension").mkdir(exist_ok=True)
    (out / "scripts").mkdir(exist_ok=True)
    if extension_zip is None:
        from .build import build_extension

        with tempfile.TemporaryDirectory(prefix=".farm-zip-", dir=out) as tmp:
            shutil.move(build_extension(Path(tmp), offline=offline), out / BUNDLE_ZIP)
    else:
        shutil.copyfile(extension_zip, out / BUNDLE_ZIP)
    shutil.copyfile(TEMPLATE, out / "template.yaml")
    shutil.copyfile(WORKER, out / BUNDLE_WORKER)
    frame_range = f"{first}-{last}"
    values = {"JobName": name or f"Pyramid: {blend.name} {frame_range}", "SceneFile": str(blend),
              "Frames": frame_range, "ChunkSize": int(chunk), "OutputPattern": pattern,
              "PyramidSettings": json.dumps(settings or {})}
    if output is not None:
        values["OutputDir"] = str(Path(output).resolve())
    if blender:
        values["BlenderExecutable"] = str(blender)
    document = {"parameterValues": [{"name": k, "value": v} for k, v in values.items()]}
    atomic_write(out / PARAMETER_VALUES, json.dumps(document, indent=2) + "\n")
    return out


def read_parameter_values(bundle: Path) -> dict:
    """The bundle's ``parameter_values.json`` as {name: value}."""
    document = json.loads((Path(bundle) / PARAMETER_VALUES).read_text())
    return {p["name"]: p["value"] for p in document.get("parameterValues", [])}


def openjd_parameter_args(bundle: Path, **overrides) -> list[str]:
    """``-p NAME=VALUE`` arguments for ``openjd run`` with the bundle's values (``openjd run`` reads job
    parameters as a mapping, not Deadline Cloud's ``parameterValues`` list), ``overrides`` replacing some."""
    values = {**read_parameter_values(bundle), **overrides}
    return [a for k, v in values.items() for a in ("-p", f"{k}={v}")]
