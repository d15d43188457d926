"""The worker side of the Pyramid farm bundle (``farm/template.yaml``): runs inside Blender on a render node.

    blender -b --python-exit-code 3 --python pyramid_worker.py -- probe
    blender -b FILE -E PYRAMID -o PATTERN -s START -e END --python-exit-code 3 --python pyramid_worker.py -a \
        -- task SETTINGS.json FRAMES.txt OUTPUT_DIR

``probe`` (the job environment, once per session) checks what rendering needs and says what is missing: a
Blender older than 4.2, the Pyramid extension not installed or not enabled in this Blender's user folder,
numpy missing from Blender's Python, or no headless OpenGL 4.3 context (the extension's own
``gpu.context.get_context``, made in the extension's GL thread as a render would, so its ``GLUnavailable``
message is what the task log shows). ``task`` (each chunk, after ``-E``/``-o``/``-s``/``-e`` and before
``-a``) checks the same, then sets the ``scene.pyramid`` values of SETTINGS.json (Reuse Across Frames off
unless they turn it on: a frame renders the same in any chunk), multilayer OpenEXR output (every pass),
overwriting on and placeholders off, removes the chunk's own frame files if an earlier try left any (so a
rerun replaces exactly its frames and no other chunk's), and writes the chunk's file names, relative to
OUTPUT_DIR, into FRAMES.txt for the task script to check after Blender exits.

Any failure ends Blender with a message on stderr that starts with ``Pyramid:`` and exit status 1.
"""

import importlib
import json
import os
import sys
from pathlib import Path

import bpy

EXTENSION = "bl_ext.user_default.pyramid"
MIN_BLENDER = (4, 2)


def fail(message: str):
    raise SystemExit(f"Pyramid: {message}")


def _extension():
    """The installed extension's package, or a failure saying why it cannot be used."""
    version = tuple(bpy.app.version[:2])
    if version < MIN_BLENDER:
        fail(f"this is Blender {bpy.app.version_string}; the Pyramid extension needs Blender "
             f"{MIN_BLENDER[0]}.{MIN_BLENDER[1]} or later")
    user = bpy.utils.user_resource("EXTENSIONS")
    if EXTENSION not in bpy.context.preferences.addons:
        fail(f"the Pyramid extension ({EXTENSION}) is not installed and enabled in this Blender's user folder "
             f"(extensions in {user}); install it with `blender --command extension install-file -r "
             "user_default -e pyramid.zip`")
    try:
        package = importlib.import_module(EXTENSION)
    except ImportError as exc:
        fail(f"the Pyramid extension is enabled but does not import ({exc}); reinstall it")
    requirements = importlib.import_module(EXTENSION + ".engine.requirements")
    problem = requirements.missing()
    if problem:
        fail(problem)
    return package


def _gl_renderer() -> str:
    """Make the extension's GL context in its GL thread (where renders use it) and name the renderer."""
    context = importlib.import_module(EXTENSION + ".gpu.context")
    glthread = importlib.import_module(EXTENSION + ".engine.glthread")

    def make():
        ctx = context.get_context()
        return f"{context.renderer_name(ctx)}, OpenGL {ctx.version_code // 100}.{ctx.version_code % 100 // 10}"

    try:
        return glthread.run_gl(make)
    except context.GLUnavailable as exc:
        fail(f"no OpenGL context to render with on this worker: {exc}")
    raise AssertionError("unreachable")


def _manifest_version(package) -> str:
    import tomllib

    path = Path(package.__file__).with_name("blender_manifest.toml")
    try:
        with open(path, "rb") as f:
            return str(tomllib.load(f).get("version", "?"))
    except OSError:
        return "?"


def probe():
    package = _extension()
    renderer = _gl_renderer()
    print(f"Pyramid: Blender {bpy.app.version_string}, Pyramid {_manifest_version(package)} "
          f"({Path(package.__file__).parent}), GL {renderer}", flush=True)


def task(settings_file: str, frames_file: str, output_dir: str):
    _extension()
    if not bpy.data.filepath:
        fail("Blender did not open the scene file (it must come before the render arguments)")
    scene = bpy.context.scene
    if scene.render.engine != "PYRAMID":
        fail(f"the scene renders with {scene.render.engine!r}, not PYRAMID: Blender did not find the Pyramid "
             "engine (is the extension enabled?)")
    renderer = _gl_renderer()
    try:
        settings = json.loads(Path(settings_file).read_text() or "{}")
    except (OSError, ValueError) as exc:
        fail(f"cannot read the Pyramid settings {settings_file}: {exc}")
    if not isinstance(settings, dict):
        fail(f"the Pyramid settings must be a JSON object, not {settings!r}")
    # A frame renders the same whatever chunk it falls in (a rerun on another node matches it): no reuse of
    # the chunk's frame before unless the job's settings ask for it.
    settings = {"reuse_frames": False, **settings}
    for key, value in settings.items():
        if key not in scene.pyramid.bl_rna.properties or key == "rna_type":
            fail(f"unknown Pyramid setting {key!r}")
        try:
            setattr(scene.pyramid, key, value)
        except (TypeError, ValueError) as exc:
            fail(f"cannot set the Pyramid setting {key} to {value!r}: {exc}")
    compat = importlib.import_module(EXTENSION + ".compat")
    render = scene.render
    compat.set_multilayer_exr(render.image_settings)
    render.use_file_extension = True
    render.use_overwrite = True
    render.use_placeholder = False
    out = Path(output_dir).resolve()
    names = []
    for frame in range(scene.frame_start, scene.frame_end + 1, max(1, scene.frame_step)):
        path = Path(bpy.path.abspath(render.frame_path(frame=frame))).resolve()
        try:
            names.append(path.relative_to(out).as_posix())
        except ValueError:
            fail(f"frame {frame} would be written to {path}, outside the output folder {out}")
        if path.is_file():
            os.remove(path)
    Path(frames_file).write_text("".join(n + "\n" for n in names))
    print(f"Pyramid: rendering frames {scene.frame_start}-{scene.frame_end} of {bpy.data.filepath} with "
          f"{renderer} into {out}", flush=True)


def main(argv):
    args = argv[argv.index("--") + 1:] if "--" in argv else []
    if args[:1] == ["probe"] and len(args) == 1:
        probe()
    elif args[:1] == ["task"] and len(args) == 4:
        task(*args[1:])
    else:
        fail(f"usage: blender ... --python pyramid_worker.py -- probe | task SETTINGS FRAMES OUTPUT_DIR (got {args})")


main(sys.argv)
