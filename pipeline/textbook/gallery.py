"""``DIR/index.md``: the gallery of a full ``camloop textbook`` run.

Per section: its title and the book's equation numbers, the checks (value, tolerance, verdict), the
figures inline and, folded, everything the section printed.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from pipeline.formats.io import atomic_write_text
from pipeline.textbook.common import SectionResult, fmt

__all__ = ["index_markdown", "write_index"]


def _anchor(result: SectionResult) -> str:
    return "s-" + result.section.lower().replace(".", "-")


def index_markdown(results: Sequence[SectionResult], out_dir: Path) -> str:
    """The gallery page for ``results`` (figures linked relative to ``out_dir``)."""
    checks = sum(len(r.checks) for r in results)
    failed = sum(len(r.failed) for r in results)
    figures = sum(len(r.figures) for r in results)
    seconds = sum(r.seconds for r in results)
    out = [
        "# camloop textbook companion: the gallery",
        "",
        "Written by `camloop textbook`; the guide to the book's sections is docs/textbook/README.md in the "
        "camloop repository.",
        "",
        f"{len(results)} sections, {checks} checks ({failed} failed), {figures} figures, {seconds:.1f} s.",
        "",
        "| section | title | equations | checks | figures | seconds |",
        "|---|---|---|---|---|---|",
    ]
    for r in results:
        verdict = f"{len(r.checks) - len(r.failed)}/{len(r.checks)}"
        out.append(
            f"| [{r.section}](#{_anchor(r)}) | {r.title} | {', '.join(r.equations)} | {verdict} | "
            f"{len(r.figures)} | {r.seconds:.1f} |"
        )
    for r in results:
        out += ["", f'<a id="{_anchor(r)}"></a>', "", f"## {r.section} {r.title}", ""]
        if r.equations:
            out += [f"The book's equations: {', '.join(r.equations)}.", ""]
        if r.checks:
            out += ["| check | value | | tolerance | |", "|---|---|---|---|---|"]
            for c in r.checks:
                out.append(
                    f"| {c.name} | {fmt(c.value)} | {c.relation} | {fmt(c.tolerance)} | "
                    f"{'ok' if c.passed else '**FAIL**'} |"
                )
            out.append("")
        for path in r.figures:
            rel = Path(path).relative_to(out_dir) if Path(path).is_relative_to(out_dir) else Path(path)
            out += [f"![{rel.stem}]({rel.as_posix()})", ""]
        out += ["<details><summary>printed</summary>", "", "```", *r.lines, "```", "", "</details>"]
    return "\n".join(out) + "\n"


def write_index(results: Sequence[SectionResult], out_dir: str | Path) -> Path:
    """Write ``out_dir/index.md`` for ``results``; returns its path."""
    out_dir = Path(out_dir)
    path = out_dir / "index.md"
    atomic_write_text(path, index_markdown(results, out_dir))
    return path
