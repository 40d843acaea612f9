"""The book's errata and the differences page (pipeline/textbook/errata.py, differences.py).

For every math erratum the book's value is off the independent reference by at least the entry's
``tol_wrong`` and the correction is within its ``tol_right``; the differences page's numbers are
recomputed and its checks pass.
"""

from __future__ import annotations

import pytest

from pipeline.textbook import differences, errata

MATH = [e for e in errata.ERRATA if e.kind == "math"]
RENDERS = {"E12"}  # measured on renders


def _param(e):
    marks = [pytest.mark.render] if e.id in RENDERS else []
    return pytest.param(e, id=e.id, marks=marks)


def test_every_entry_has_a_known_kind_and_math_entries_have_a_check():
    ids = [e.id for e in errata.ERRATA]
    assert len(ids) == len(set(ids))
    assert {e.kind for e in errata.ERRATA} == {"math", "gap", "edit"}
    assert all((e.check is not None) == (e.kind == "math") for e in errata.ERRATA)
    assert [e.id for e in MATH] == [f"E{k}" for k in range(1, 19)]


@pytest.mark.parametrize("erratum", [_param(e) for e in MATH])
def test_the_book_is_wrong_and_the_correction_right(erratum):
    ev = erratum.check()
    assert abs(ev.printed - ev.reference) >= erratum.tol_wrong, ev
    assert abs(ev.corrected - ev.reference) <= erratum.tol_right, ev
    assert ev.what


def test_the_decisive_numbers_of_a_few_entries():
    # The values errata.md quotes, recomputed.
    assert errata._e4().printed == pytest.approx(25 / 3)  # w = 6: (6, 8, 10) / 6 vs (6, 8, 10)
    assert errata._e6().printed == pytest.approx(1.115355, abs=1e-6)
    assert errata._e11().reference == pytest.approx(4000 / 1.4 - 4000 / 1.5)
    assert errata._e16().printed == pytest.approx(2e-3, rel=0.01)  # first order: 2 omega_x
    assert errata._e17().printed > 400 and errata._e17().corrected < 1e-11


@pytest.mark.render
def test_the_differences_page_numbers(tmp_path):
    lines = []
    result = differences.run(tmp_path, lines.append)
    failed = [c.line() for c in result.checks if not c.passed]
    assert not failed, failed
    text = "\n".join(lines)
    for number in ("55.87", "0.834", "(0.2464, 0.2518)", "(1146.72, -140.22)", "62.727", "2.513"):
        assert number in text, number
