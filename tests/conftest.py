"""Shared fixtures: one headless GL context per session (failing a test that leaves a GL error), the
shared data folder (tests that need it skip with a message when it is absent), small helpers."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

# Test helpers next to this file (compare.py, ...) import by name; pytest runs in importlib mode because
# the repo root is itself a package (the extension).
sys.path.insert(0, str(Path(__file__).resolve().parent))

ROOT = Path(__file__).resolve().parents[1]
SHARED_DATA = ROOT.parent / "shared" / "data"
PAPER_IMAGES = SHARED_DATA / "paper_images"


@pytest.fixture(scope="session")
def gl_context():
    from pyramid.gpu.context import get_context

    return get_context()


@pytest.fixture
def gl(gl_context):
    """The GL context; the test fails if it leaves a GL error behind."""
    yield gl_context
    assert gl_context.error == "GL_NO_ERROR"


@pytest.fixture(scope="session")
def paper_images():
    if not PAPER_IMAGES.is_dir():
        pytest.skip(f"shared reference images not present at {PAPER_IMAGES}")
    return sorted(p for p in PAPER_IMAGES.rglob("*.jpg"))
