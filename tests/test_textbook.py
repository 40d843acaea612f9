"""The textbook companion (pipeline/textbook, `camloop textbook`): every section runs, checks and draws.

Per-section tests run the sections that need no renderer (milliseconds to a second each); the
sections that render run in the one full-gallery test, which drives `camloop textbook --out DIR`
itself, times it against the issue's budget and checks that every number the docs/textbook pages
state is one the code printed. The README's nautilus figure is regenerated and compared.
"""

from __future__ import annotations

import re
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from pipeline import textbook
from pipeline.cli.main import main
from pipeline.cli.textbook import EXIT_CHECK_FAILED
from pipeline.textbook.common import Check, Page, SectionResult, equation_labels

REPO = Path(__file__).resolve().parents[1]
DOCS = REPO / "docs" / "textbook"
NAUTILUS = DOCS / "figures" / "2_4_4_nautilus.png"
BUDGET_S = 180.0  # the issue: the whole gallery in under 3 minutes

# Sections that never create a renderer: cheap enough to test one by one.
NO_RENDER = (
    "1.1",
    "1.2",
    "1.3",
    "1.4",
    "1.5",
    "2.2",
    "2.2.2",
    "2.2.4.1",
    "2.2.4.2",
    "2.2.5.1",
    "2.4.1",
    "2.4.3",
    "A.1",
    "A.2",
    "A.3",
    "B.1",
    "B.2",
    "B.3",
)


def assert_figure(path: Path) -> None:
    """A readable PNG, at least 200 x 150, not blank."""
    assert path.suffix == ".png" and path.is_file(), path
    image = cv2.imread(str(path))
    assert image is not None, path
    h, w = image.shape[:2]
    assert w >= 200 and h >= 150, (path, image.shape)
    assert image.std() > 1.0, path


def assert_section(result: SectionResult, module, out_dir: Path) -> None:
    assert result.section == module.SECTION and result.title == module.TITLE
    assert result.checks, f"{result.section} checks nothing"
    failed = [c.line() for c in result.checks if not c.passed]
    assert not failed, failed
    assert [p.name for p in result.figures] == list(module.FIGURES)
    for path in result.figures:
        assert path.parent == out_dir
        assert_figure(path)
    if module.EQUATIONS:
        assert equation_labels(module.EQUATIONS) in result.lines[0]


def test_the_registry_lists_every_module_once_in_the_book_order():
    numbers = list(textbook.sections())
    assert len(numbers) == len(set(numbers)) == len(textbook.MODULES)
    assert numbers[0] == "1.1" and numbers[-2:] == ["errata", "differences"]
    chapters = [n.split(".")[0] for n in numbers[:-2]]
    assert chapters == sorted(chapters, key=lambda c: (not c.isdigit(), c))
    figures = [f for m in textbook.sections().values() for f in m.FIGURES]
    assert len(figures) == len(set(figures)) >= 15


@pytest.mark.slow
@pytest.mark.parametrize("number", NO_RENDER)
def test_a_section_without_renders_passes_its_checks_and_draws_its_figures(number, tmp_path):
    module = textbook.sections()[number]
    lines: list[str] = []
    result = module.run(tmp_path, lines.append)
    assert tuple(lines) == result.lines
    assert_section(result, module, tmp_path)


def test_select_takes_a_section_and_its_subsections():
    assert textbook.select("2.2.4") == ["2.2.4", "2.2.4.1", "2.2.4.2"]
    assert textbook.select("2.4") == [f"2.4.{k}" for k in range(1, 7)]
    assert textbook.select("a.1") == ["A.1"]
    assert textbook.select("2.2.4.1") == ["2.2.4.1"]
    assert textbook.select(None) == list(textbook.sections())


def test_check_records_the_comparison_both_ways():
    page = Page("9.9", "test", (), Path("."), echo=lambda _: None)
    assert page.check("small", 1e-16, 1e-15).passed
    assert not page.check("big", 1e-3, 1e-15).passed
    assert page.check("off", 0.5, 0.2, at_least=True).passed
    assert not page.check("not off", 0.1, 0.2, at_least=True).passed
    result = page.done()
    assert [c.relation for c in result.checks] == ["<=", "<=", ">=", ">="]
    assert len(result.failed) == 2


def test_cli_list_names_every_section(capsys):
    assert main(["textbook", "--list"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in out] == list(textbook.sections())
    assert any(line.startswith("2.2.4.1") and "eq. 2.6" in line and "1 figure" in line for line in out)


def test_cli_one_section_writes_its_figure_and_exits_0(tmp_path, capsys):
    assert main(["textbook", "2.2.4.1", "--out", str(tmp_path)]) == 0
    captured = capsys.readouterr()
    assert "eq. 2.6 by hand vs slerp" in captured.out
    assert_figure(tmp_path / "2_2_4_1_interpolation.png")
    assert not (tmp_path / "index.md").exists()  # the gallery index only for a full run
    assert captured.err.strip().startswith("camloop textbook: 1 sections")


def test_cli_unknown_section_is_one_line_and_exit_2(tmp_path, capsys):
    assert main(["textbook", "9.9", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("camloop: SECTION: no section '9.9'")
    assert not any(tmp_path.iterdir())


def test_cli_a_failed_check_is_a_camloop_bug_exit_70(tmp_path, capsys, monkeypatch):
    module = textbook.sections()["1.1"]

    def broken(out_dir, echo=print):
        echo("== 1.1 broken")
        return SectionResult(
            "1.1", module.TITLE, (), ("== 1.1 broken",), (Check("a wrong sum", 1.0, 0.0, False),), (), 0.0
        )

    monkeypatch.setattr(module, "run", broken)
    assert main(["textbook", "1.1", "--out", str(tmp_path)]) == EXIT_CHECK_FAILED == 70
    err = capsys.readouterr().err.splitlines()
    assert err[0].startswith("FAIL 1.1: check  a wrong sum: 1 <= 0  FAIL")
    assert err[-1] == "camloop textbook: 1 check failed; this is a bug in camloop, please report it"


# ----------------------------------------------------------------------------- the docs' numbers

_DIGITS = r"-?(?:\d{1,3}(?:,\d{3})+|\d+)(?:\.\d+)?(?:e[-+]?\d+)?"
_NUMBER = re.compile(rf"(?<![\w.]){_DIGITS}(?![\w.]*\d)")
_FIGURE_REFS = re.compile(r"Figures?\s+\d[\d.]*(?:-\d[\d.]*)?(?:,\s*\d[\d.]*(?:-\d[\d.]*)?)*")


def _significant(token: str) -> int:
    mantissa = token.lstrip("-").split("e")[0].replace(",", "")
    digits = mantissa.replace(".", "").lstrip("0")
    return len(digits)


def claimed_numbers(text: str) -> list[str]:
    """Measured numbers a page states: scientific notation, >= 3 significant decimals, 1,000-grouped.

    Plain integers (sizes, counts of inputs, years) and two-digit decimals (equation numbers,
    inputs like 0.5) are not claims the code must back.
    """
    out = []
    text = _FIGURE_REFS.sub("", text)
    for token in _NUMBER.findall(text):
        if "e" in token or "," in token or ("." in token and _significant(token) >= 3):
            out.append(token)
    return out


def printed_values(text: str) -> np.ndarray:
    values = []
    for token in re.findall(_DIGITS, text):
        values.append(float(token.replace(",", "")))
    return np.unique(np.abs(np.array(values)))


def backed(token: str, printed: np.ndarray) -> bool:
    value = abs(float(token.replace(",", "")))
    n = max(1, _significant(token))
    return bool(np.any([float(f"{p:.{n}g}") == value for p in printed[np.isclose(printed, value, rtol=0.05)]]))


def test_claimed_numbers_reads_measurements_not_equation_numbers():
    text = (
        "eq. 2.6 and 3.3.2 (section) at 640 x 480, k1 = -0.6: 2.2e-16, 0.541, 276,184 px, 516.8, 30 deg "
        "(Figures 2.9-2.16, 3.1-3.14)"
    )
    assert claimed_numbers(text) == ["2.2e-16", "0.541", "276,184", "516.8"]
    printed = printed_values("error 2.22e-16; sigma 0.5412; count 276,184; fx 516.81")
    assert all(backed(t, printed) for t in claimed_numbers(text))
    assert not backed("0.542", printed)


# ----------------------------------------------------------------------------- the whole gallery


@pytest.mark.render
@pytest.mark.slow
def test_the_whole_gallery_within_budget_every_check_passes_and_the_docs_numbers_are_printed(tmp_path, capsys):
    start = time.perf_counter()
    code = main(["textbook", "--out", str(tmp_path)])
    seconds = time.perf_counter() - start
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert seconds < BUDGET_S, seconds
    modules = textbook.sections()
    figures = [tmp_path / f for m in modules.values() for f in m.FIGURES]
    for path in figures:
        assert_figure(path)
    for module in modules.values():
        if module.EQUATIONS:
            assert f"== {module.SECTION} {module.TITLE}  ({equation_labels(module.EQUATIONS)})" in captured.out
    index = (tmp_path / "index.md").read_text()
    linked = re.findall(r"!\[[^\]]*\]\(([^)]+\.png)\)", index)
    assert len(linked) == len(figures) >= 15
    assert all((tmp_path / name).is_file() for name in linked)
    assert "**FAIL**" not in index
    printed = printed_values(captured.out)
    for page in sorted(DOCS.glob("*.md")):
        if page.name == "PLAN.md":
            continue
        missing = [t for t in claimed_numbers(page.read_text()) if not backed(t, printed)]
        assert not missing, f"{page.name}: numbers the code does not print: {missing}"
    fresh = cv2.imread(str(tmp_path / NAUTILUS.name))
    committed = cv2.imread(str(NAUTILUS))
    assert committed is not None and fresh.shape == committed.shape
    assert np.mean(np.abs(fresh.astype(int) - committed.astype(int)) > 8) < 0.01


@pytest.mark.render
def test_the_readme_nautilus_figure_is_what_section_2_4_4_draws(tmp_path):
    result = textbook.run_section("2.4.4", tmp_path, echo=lambda _: None)
    assert_section(result, textbook.sections()["2.4.4"], tmp_path)
    fresh = cv2.imread(str(result.figures[0]))
    committed = cv2.imread(str(NAUTILUS))
    assert committed is not None, f"{NAUTILUS} is missing: copy the section's figure there"
    assert fresh.shape == committed.shape
    # Renders are deterministic here; allow 1 % of pixels to move by a few levels elsewhere.
    assert np.mean(np.abs(fresh.astype(int) - committed.astype(int)) > 8) < 0.01
    assert "2_4_4_nautilus.png" in (REPO / "README.md").read_text()
