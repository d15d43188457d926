"""The extension as a user gets it: the zip built by ``bin/pyramid build``, validated by Blender's own
tool, installed into an isolated user folder and enabled; registration that leaves nothing behind."""

from __future__ import annotations

import subprocess
import sys
import zipfile

import pytest
from blender_harness import built_zip, installed_home, run_script

from pyramid.commands.build import blender_ext_script, read_manifest

pytestmark = pytest.mark.blender


def test_manifest_declares_the_wheels_for_four_platforms():
    manifest = read_manifest()
    assert manifest["schema_version"] == "1.0.0"
    assert manifest["blender_version_min"] >= "4.2.0"
    assert all(lic.startswith("SPDX:") for lic in manifest["license"])
    wheels = manifest["wheels"]
    for platform_tag in ("manylinux", "win_amd64", "macosx_11_0_arm64", "macosx_10_9_x86_64"):
        names = [w for w in wheels if platform_tag in w]
        assert any("/moderngl-" in w for w in names) and any("/glcontext-" in w for w in names), platform_tag
    assert all("cp311" in w for w in wheels)


def test_built_zip_validates_and_holds_only_the_extension():
    path = built_zip()
    assert path.name == f"{read_manifest()['id']}-{read_manifest()['version']}.zip"
    res = subprocess.run([sys.executable, str(blender_ext_script()), "validate", str(path)],
                         capture_output=True, text=True, timeout=120, check=False)
    assert res.returncode == 0, res.stdout + res.stderr
    names = zipfile.ZipFile(path).namelist()
    assert "blender_manifest.toml" in names and "__init__.py" in names
    assert "engine/__init__.py" in names and "gpu_shaders/pass_sample.glsl" in names
    assert sum(n.startswith("wheels/") for n in names) == len(read_manifest()["wheels"])
    for unwanted in ("tests/", "bench/", "commands/", "cli.py", ".git", "__pycache__", ".venv"):
        assert not any(n.startswith(unwanted) or f"/{unwanted}" in n for n in names), unwanted


def test_install_enables_the_engine_in_an_isolated_user_folder():
    home = installed_home()
    ext = home / ".config" / "blender"
    installed = list(ext.glob("*/extensions/user_default/pyramid/blender_manifest.toml"))
    assert len(installed) == 1
    site = list(ext.glob("*/extensions/.local/lib/python3.11/site-packages/moderngl/__init__.py"))
    assert len(site) == 1, "the bundled moderngl wheel was not installed"


def test_register_unregister_twenty_times_leaves_nothing_behind():
    result = run_script("register_cycle.py", "20", timeout=300)
    assert result["mismatches"] == []
    assert result["pyramid_in_enum_when_on"] and not result["pyramid_in_enum_when_off"]
    added = result["enabled_adds"]
    assert "PYRAMID" in added["engines"]["only_after"]
    assert "pyramid" in added["scene_props"]["only_after"]
    assert "RENDER_PT_pyramid" in added["types"]["only_after"]
    assert "DATA_PT_camera" in added["panels"]["only_after"]
