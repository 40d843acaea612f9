"""The package's size limits (issue 9), so they cannot creep back: no module over 700 lines, no
function over 100 lines, none with more than 8 parameters.

numba kernels are exempt from the function limits: a kernel takes its arrays one by one (no
objects cross into nopython code) and keeps its loop nest in one body.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SOURCES = sorted((ROOT / "pipeline").rglob("*.py"))
MAX_MODULE_LINES = 700
MAX_FUNCTION_LINES = 100
MAX_PARAMETERS = 8
NUMBA_DECORATORS = ("numba.", "njit", "jit", "vectorize", "guvectorize", "stencil")


def functions(tree: ast.AST) -> list[ast.FunctionDef | ast.AsyncFunctionDef]:
    """Every function and method, nested ones included, in source order."""
    found = [node for node in ast.walk(tree) if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))]
    return sorted(found, key=lambda fn: fn.lineno)


def is_numba_kernel(fn: ast.FunctionDef | ast.AsyncFunctionDef) -> bool:
    return any(ast.unparse(d).startswith(NUMBA_DECORATORS) for d in fn.decorator_list)


def parameter_count(fn: ast.FunctionDef | ast.AsyncFunctionDef) -> int:
    """Every parameter (positional-only, positional, keyword-only, *args, **kwargs), less self / cls."""
    a = fn.args
    names = [p.arg for p in a.posonlyargs + a.args]
    count = len(names) + len(a.kwonlyargs) + (a.vararg is not None) + (a.kwarg is not None)
    return count - (bool(names) and names[0] in ("self", "cls"))


def function_lines(fn: ast.FunctionDef | ast.AsyncFunctionDef) -> int:
    """From the ``def`` line (decorators left out) to the last line of the body, docstring included."""
    return fn.end_lineno - fn.lineno + 1


def oversized(source: Path) -> list[str]:
    text = source.read_text()
    where = source.relative_to(ROOT)
    found = []
    lines = len(text.splitlines())
    if lines > MAX_MODULE_LINES:
        found.append(f"{where}: {lines} lines > {MAX_MODULE_LINES}")
    for fn in functions(ast.parse(text)):
        if is_numba_kernel(fn):
            continue
        if function_lines(fn) > MAX_FUNCTION_LINES:
            found.append(f"{where}:{fn.lineno} {fn.name}: {function_lines(fn)} lines > {MAX_FUNCTION_LINES}")
        if parameter_count(fn) > MAX_PARAMETERS:
            found.append(f"{where}:{fn.lineno} {fn.name}: {parameter_count(fn)} parameters > {MAX_PARAMETERS}")
    return found


def test_the_measures():
    tree = ast.parse(
        "import numba\n"
        "class C:\n"
        "    def m(self, a, /, b, *args, c, **kw):\n"
        "        pass\n"
        "@numba.njit(cache=True)\n"
        "def k(a, b):\n"
        "    '''doc'''\n"
        "    return a\n"
        "def f(a, b=1):\n"
        "    return a\n"
    )
    m, k, f = functions(tree)
    assert (parameter_count(m), parameter_count(k), parameter_count(f)) == (5, 2, 2)
    assert [is_numba_kernel(fn) for fn in (m, k, f)] == [False, True, False]
    assert (function_lines(m), function_lines(k)) == (2, 3)


def test_the_package_is_read():
    assert len(SOURCES) > 50


@pytest.mark.slow
@pytest.mark.parametrize("source", SOURCES, ids=lambda p: str(p.relative_to(ROOT / "pipeline")))
def test_modules_and_functions_within_the_limits(source):
    assert oversized(source) == []
