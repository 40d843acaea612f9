"""camloop as a user installs it: the wheel, in a fresh virtualenv, runs `camloop demo` from another folder.

Offline by construction: the wheel is built with the running environment's setuptools
(``--no-build-isolation``), installed with ``--no-deps --no-index``, and the new virtualenv sees the
dependencies through a ``.pth`` file naming this environment's site-packages. No PYTHONPATH reaches
the subprocesses, so the demo imports the installed ``pipeline`` and reads the default scene from
the wheel's package data.
"""
from __future__ import annotations

import importlib.metadata
import json
import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
DEFAULT_SCENE_FILES = {"scene.yaml", "room.glb", "table.glb", "shelf.glb", "crate.glb", "ball.glb", "can.glb",
                       "torus.glb", "vase.glb"}


def _setuptools_builds_wheels() -> bool:
    try:
        major = int(importlib.metadata.version("setuptools").split(".")[0])
    except importlib.metadata.PackageNotFoundError:
        return False
    return major >= 77  # pyproject.toml's build-system.requires


@pytest.fixture
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The camloop wheel, built offline from a copy of the source tree (the checkout stays clean)."""
    if not _setuptools_builds_wheels():
        message = ("setuptools >= 77 (pyproject.toml build-system) is not installed here; "
                   "scripts/bootstrap.sh installs the locked one")
        if os.environ.get("CI"):
            pytest.fail(message)
        pytest.skip(message)
    tmp_path = tmp_path_factory.mktemp("wheel")
    src = tmp_path / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(REPO / name, src / name)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    shutil.copytree(REPO / "pipeline", src / "pipeline", symlinks=True, ignore=ignore)
    shutil.copytree(REPO / "assets", src / "assets", ignore=ignore)
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--no-index", "-q",
          "-w", str(tmp_path / "dist"), str(src)], cwd=tmp_path)
    (path,) = (tmp_path / "dist").glob("camloop-*.whl")
    return path


@pytest.mark.render
@pytest.mark.slow
def test_installed_wheel_runs_the_demo_from_another_folder(wheel, tmp_path):
    # The wheel holds every module of the package and the default scene, nothing else of the checkout.
    names = set(zipfile.ZipFile(wheel).namelist())
    modules = {p.relative_to(REPO).as_posix() for p in (REPO / "pipeline").rglob("*.py")
               if "__pycache__" not in p.parts and p.relative_to(REPO).parts[1] != "assets"}
    assert modules <= names, sorted(modules - names)
    assert {f"pipeline/assets/default/{name}" for name in DEFAULT_SCENE_FILES} <= names
    assert {"pipeline/assets/checkerboard/scene.yaml", "pipeline/assets/checkerboard/board.glb"} <= names
    assert not any(name.startswith(("tests/", "outputs/", "assets/")) for name in names)

    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", str(venv)], cwd=tmp_path)
    python = venv / "bin" / "python"
    _run([sys.executable, "-m", "pip", "--python", str(python), "install", "--no-deps", "--no-index", "-q",
          str(wheel)], cwd=tmp_path)
    # The dependencies: this environment's site-packages, appended after the venv's own.
    site = Path(_run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                     cwd=tmp_path).stdout.strip())
    deps = dict.fromkeys([sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]])
    (site / "camloop-test-deps.pth").write_text("".join(f"{path}\n" for path in deps))

    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    imported = _run([str(python), "-c", "import pipeline; print(pipeline.__file__)"], cwd=elsewhere).stdout
    assert Path(imported.strip()).resolve().is_relative_to(site.resolve())

    out = tmp_path / "demo"
    _run([str(venv / "bin" / "camloop"), "demo", "--frames", "2", "--out", str(out)], cwd=elsewhere)
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["frames"] == 2
    # The scene came from the installed package data, not from a checkout.
    assert Path(manifest["scene_file"]).is_relative_to(site.resolve() / "pipeline" / "assets" / "default")
    for name in ("rgb/000001.png", "depth/000001.png", "groundtruth.txt", "camera.json", "flythrough.mp4"):
        assert (out / name).is_file(), name
    assert list(elsewhere.iterdir()) == []


def _run(argv: list[str], cwd: Path) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    env.update(PYOPENGL_PLATFORM="osmesa", PIP_DISABLE_PIP_VERSION_CHECK="1", PIP_NO_INPUT="1")
    result = subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, f"{' '.join(argv)}\n{result.stdout}\n{result.stderr}"
    return result
