"""The versions of the packages whose output lands in a sequence: recorded in manifest.json, and
compared between a Ray driver and its actors (a mixed cluster would not render the same bytes)."""
from __future__ import annotations

import importlib.metadata
import platform

__all__ = ["package_versions"]

# Manifest key -> distribution names to try (the first one installed wins).
_VERSION_DISTS = {
    "camloop": ("camloop",),
    "numpy": ("numpy",),
    "trimesh": ("trimesh",),
    "pyrender": ("pyrender2", "pyrender"),
    "PyOpenGL": ("PyOpenGL",),
    "opencv": ("opencv-python-headless", "opencv-python", "opencv-contrib-python-headless", "opencv-contrib-python"),
    "imageio": ("imageio",),
    "imageio-ffmpeg": ("imageio-ffmpeg",),
}


def package_versions() -> dict[str, str | None]:
    """Installed versions of camloop and the packages whose output lands in a sequence (None: absent)."""
    versions: dict[str, str | None] = {"python": platform.python_version()}
    for key, dists in _VERSION_DISTS.items():
        versions[key] = None
        for dist in dists:
            try:
                versions[key] = importlib.metadata.version(dist)
                break
            except importlib.metadata.PackageNotFoundError:
                continue
    return versions
