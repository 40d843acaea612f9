"""Shared test set-up: OpenGL must use OSMesa (CPU, no display) before anything imports it."""
import os
from pathlib import Path

os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")

import pytest
from hypothesis import settings

# CI runs the property tests on a fixed, reproducible set of examples (a red CI is then a real,
# repeatable failure); a developer's run explores new random examples each time.
settings.register_profile("ci", derandomize=True, database=None)
settings.load_profile("ci" if os.environ.get("CI") else "default")

REPO = Path(__file__).resolve().parents[1]
SHARED_MESHES = REPO.parent / "shared" / "meshes"


@pytest.fixture
def shared_meshes() -> Path:
    """../shared/meshes beside the repo; tests using it skip cleanly where it is absent."""
    if not SHARED_MESHES.is_dir():
        pytest.skip("../shared/meshes is not present")
    return SHARED_MESHES
