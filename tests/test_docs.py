"""The documents name only what exists.

Every repository path (``pipeline/...``, ``tests/...``, ``assets/...`` ...) and every dotted
``pipeline.x.y`` name in README.md and docs/*.md, every dotted ``pipeline.x.y`` name in the package's
own text (docstrings and comments included), and every section that text cites as
``CONVENTIONS.md "Section"`` must exist; nothing may point outside the repository (``shared/``).
"""
from __future__ import annotations

import importlib
import itertools
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
SOURCES = sorted((ROOT / "pipeline").rglob("*.py"))
TOP_LEVEL = ("pipeline", "tests", "scripts", "benchmarks", "assets", "docs", ".ci")

# A path starts at a top-level folder (not inside another path or word) and may hold {a,b} choices.
PATH = re.compile(r"(?<![\w./-])(?:" + "|".join(map(re.escape, TOP_LEVEL)) + r")/[\w./{},-]*")
DOTTED = re.compile(r"(?<![\w.])pipeline(?:\.\w+)+")
SECTION = re.compile(r'CONVENTIONS\.md,? "([^"]+)"')


def expand_braces(text: str) -> list[str]:
    """``a/{b,c}.py`` -> ``["a/b.py", "a/c.py"]`` (several groups multiply)."""
    parts = re.split(r"\{([^{}]*)\}", text)
    choices = [[p] if i % 2 == 0 else p.split(",") for i, p in enumerate(parts)]
    return ["".join(c) for c in itertools.product(*choices)]


def mentioned_paths(text: str) -> set[str]:
    found = set()
    for match in PATH.findall(text):
        for path in expand_braces(match.rstrip(".,")):
            found.add(path)
    return found


def has(obj: object, name: str) -> bool:
    """An attribute, or a field of a dataclass (fields without a default are not class attributes)."""
    return hasattr(obj, name) or name in getattr(obj, "__dataclass_fields__", {})


def resolves(dotted: str) -> bool:
    """True when ``dotted`` is a module, or a module followed by attributes (or dataclass fields) that exist."""
    parts = dotted.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:cut]))
        except ModuleNotFoundError:
            continue
        for name in parts[cut:]:
            if not has(obj, name):
                return False
            obj = getattr(obj, name, None)
        return True
    return False


def conventions_headings() -> list[str]:
    lines = (ROOT / "docs" / "CONVENTIONS.md").read_text().splitlines()
    return [line.lstrip("#").strip().replace("`", "") for line in lines if line.startswith("#")]


def test_the_expected_documents_are_there():
    assert [p.name for p in DOCS] == ["README.md", "ARCHITECTURE.md", "CONVENTIONS.md"]
    assert len(SOURCES) > 50


def test_expand_braces_and_path_pattern():
    assert expand_braces("pipeline/{a,b}/{c,d}.py") == [
        "pipeline/a/c.py", "pipeline/a/d.py", "pipeline/b/c.py", "pipeline/b/d.py"]
    text = "see `pipeline/scene/{schema,specs}.py`, SEQ_DIR/pipeline/x and pipeline/render/."
    assert mentioned_paths(text) == {"pipeline/scene/schema.py", "pipeline/scene/specs.py", "pipeline/render/"}
    assert resolves("pipeline.geometry.camera.project")
    assert not resolves("pipeline.geometry.camera.no_such_function")
    assert not resolves("pipeline.no_such_module")
    assert resolves("pipeline.scene.Scene.noise")  # a dataclass field


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_every_path_a_document_names_exists(doc):
    missing = sorted(p for p in mentioned_paths(doc.read_text()) if not (ROOT / p).exists())
    assert missing == []


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_every_dotted_name_a_document_names_exists(doc):
    missing = sorted({d for d in DOTTED.findall(doc.read_text()) if not resolves(d)})
    assert missing == []


def test_every_dotted_name_in_the_package_exists():
    missing = sorted({
        f"{src.relative_to(ROOT)}: {d}"
        for src in SOURCES for d in DOTTED.findall(src.read_text()) if not resolves(d.rstrip("."))
    })
    assert missing == []


def test_every_cited_conventions_section_exists():
    headings = conventions_headings()
    cited = {
        (path.relative_to(ROOT), name)
        for path in DOCS + SOURCES for name in SECTION.findall(path.read_text())
    }
    assert cited, "the pattern finds the citations"
    missing = sorted(f"{path}: {name}" for path, name in cited
                     if not any(h.startswith(name) for h in headings))
    assert missing == []


def test_nothing_points_outside_the_repository():
    hits = [f"{p.relative_to(ROOT)}:{i}" for p in DOCS + SOURCES
            for i, line in enumerate(p.read_text().splitlines(), 1) if "shared/" in line]
    assert hits == []
