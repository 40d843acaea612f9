"""The textbook companion: every section of the seed textbook done with camloop, checked and pictured.

The book is *3D-Vision Learning By Doing* (v1.0, 2021); docs/textbook/README.md is the guide. One
small module per section, in the book's order (:data:`MODULES`); each defines ``SECTION``, ``TITLE``,
``EQUATIONS`` (the book's equation numbers it covers), ``FIGURES`` (the files it writes) and
``run(out_dir, echo) -> SectionResult``. ``camloop textbook`` runs them (:mod:`pipeline.cli.textbook`).

Exercises get their own numbers: exercise 2.4 #4 is section ``2.4.4``, 3.3 #2 is ``3.3.2``; the
book has no subsections there, so the numbers cannot clash.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from pathlib import Path
from types import ModuleType

from pipeline.errors import CamloopError
from pipeline.textbook.common import SectionResult

__all__ = ["MODULES", "sections", "select", "run_section", "SectionResult"]

MODULES = (
    "ch1_products",
    "ch1_coordinates",
    "ch1_frames",
    "ch1_matmul",
    "ch1_bases",
    "ch2_translation",
    "ch2_rotation2d",
    "ch2_axis_rotations",
    "ch2_axis_angle",
    "ch2_euler",
    "ch2_quaternions",
    "ch2_interpolation",
    "ch2_double_cover",
    "ch2_conversions",
    "ch2_composition",
    "ch2_similarity",
    "ex2_4_1",
    "ex2_4_2",
    "ex2_4_3",
    "ex2_4_4",
    "ex2_4_5",
    "ex2_4_6",
    "ch3_pinhole",
    "ch3_aperture",
    "ch3_distortion",
    "ch3_rgbd",
    "ch3_alignment",
    "ex3_3_1",
    "ex3_3_2",
    "ex3_3_3",
    "ch4_point_cloud",
    "ch4_voxels",
    "ch4_mesh",
    "appa_norms",
    "appa_dof",
    "appa_blocks",
    "appb_rodrigues",
    "appb_quaternions",
    "appb_slerp",
    "errata",
    "differences",
)
"""Section modules of this package, in the book's order (errata and differences last)."""


def sections() -> dict[str, ModuleType]:
    """Section number (``"2.2.4.1"``, ``"A.1"``, ``"errata"``) -> its module, in the book's order."""
    out = {}
    for name in MODULES:
        module = importlib.import_module(f"pipeline.textbook.{name}")
        out[module.SECTION] = module
    return out


def select(prefix: str | None) -> list[str]:
    """The section numbers ``prefix`` names: itself and its subsections (``2.2`` -> 2.2 ... 2.2.5.2).

    None selects every section. Raises CamloopError (naming the known sections) if none matches.
    """
    numbers = list(sections())
    if prefix is None:
        return numbers
    key = prefix.strip()
    chosen = [n for n in numbers if n.lower() == key.lower() or n.lower().startswith(key.lower() + ".")]
    if not chosen:
        raise CamloopError(
            f"no section {prefix!r}; sections are {', '.join(numbers)} (see camloop textbook --list)", field="SECTION"
        )
    return chosen


def run_section(number: str, out_dir: str | Path, echo: Callable[[str], None] = print) -> SectionResult:
    """Run one section (its exact number, see :func:`select`) writing its figures into ``out_dir``."""
    return sections()[number].run(Path(out_dir), echo)
