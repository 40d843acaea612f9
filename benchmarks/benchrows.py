"""The benchmark report: one protocol every bench_*.py speaks, and `benchmarks/run all` that collects it.

The protocol (adopting it takes a function and two lines)
    A bench script keeps its own ``main()`` (run alone it prints what it always printed) and adds a
    function ``rows(quick: bool) -> list[dict]`` that measures and returns its figures, each made by
    :func:`row`; ``quick`` asks for small sizes (the whole ``run all --quick`` table takes minutes).
    Its ``__main__`` block becomes ``benchrows.run(main, rows)``: with ``--rows`` (and ``--quick``)
    on the command line the rows are printed as JSON lines prefixed by :data:`PREFIX`, otherwise
    ``main()`` runs as before. Anything else the script prints is ignored by ``run all``. A script
    that is missing, or fails, costs its rows only (the failure is listed under the table)::

        import benchrows

        def rows(quick: bool = False) -> list[dict]:
            t_ours, t_peer = measure(small if quick else full)
            return [benchrows.row("what was done", "items/s", n / t_ours, peer=n / t_peer,
                                  peer_name="OpenCV", target=">= 1")]

        if __name__ == "__main__":
            benchrows.run(main, rows)

A row
    ``work`` what was measured (the case, in words); ``unit`` of the figures; ``camloop`` and ``peer``
    (None without one; ``peer_name`` says which); ``higher_is_better`` (rates: True, times and
    errors: False); ``ratio`` is computed: how many times better camloop is than the peer (> 1:
    camloop ahead, whatever the unit); ``limit`` (same unit) a physical bound where one exists
    (memory bandwidth over the least bytes moved, cores x a per-core rate) and ``limit_basis`` how it
    was obtained; ``target`` the issue's target for the ratio, in words (``">= 0.9"``).

Collecting
    ``python benchmarks/benchrows.py all [--quick] [--out benchmarks/RESULTS.md]`` (what
    ``benchmarks/run all`` does, in .venv-bench) runs every benchmarks/bench_*.py with ``--rows`` in its
    own process, one after the other, prints one table and writes it to RESULTS.md with the machine
    (CPU model, cores, memory, numpy's copy bandwidth) and the load average before each script.
"""
from __future__ import annotations

import json
import math
import os
import platform
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

PREFIX = "camloop-bench-row "
HERE = Path(__file__).resolve().parent


def row(work: str, unit: str, camloop: float, *, peer: float | None = None, peer_name: str | None = None,
        higher_is_better: bool = True, limit: float | None = None, limit_basis: str | None = None,
        target: str | None = None) -> dict[str, Any]:
    """One figure of a benchmark, JSON-ready (see the module docstring)."""
    if peer is not None and camloop > 0 and peer > 0:
        ratio = camloop / peer if higher_is_better else peer / camloop
    else:
        ratio = None
    return {"work": work, "unit": unit, "camloop": float(camloop), "peer": None if peer is None else float(peer),
            "peer_name": peer_name, "higher_is_better": bool(higher_is_better), "ratio": ratio,
            "limit": None if limit is None else float(limit), "limit_basis": limit_basis, "target": target}


def run(main: Callable[[], None], rows: Callable[[bool], list[dict]]) -> None:
    """A bench script's entry point: its rows with ``--rows`` (``--quick``: small sizes), else ``main()``."""
    if "--rows" not in sys.argv[1:]:
        main()
        return
    for r in rows("--quick" in sys.argv[1:]):
        print(PREFIX + json.dumps(r), flush=True)


def copy_bandwidth(n_bytes: int = 256 * 2**20, repeats: int = 5) -> float:
    """Sustained read + write bandwidth (bytes/s) of one large ``np.copyto``: the memory bound."""
    import numpy as np

    src = np.ones(n_bytes // 8)
    dst = np.empty_like(src)
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        np.copyto(dst, src)
        best = min(best, time.perf_counter() - t0)
    return 2 * n_bytes / best


# --------------------------------------------------------------------------------------------- collecting

def machine() -> dict[str, Any]:
    """CPU model, cores (present and usable), memory, OS and Python of this machine."""
    model = platform.processor() or "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    mem_gb = None
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal"):
                mem_gb = int(line.split()[1]) / 2**20
    except OSError:
        pass
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return {"cpu": model, "cores": os.cpu_count(), "usable_cores": usable, "memory_gb": mem_gb,
            "os": f"{platform.system()} {platform.release()}", "python": platform.python_version()}


def collect(script: Path, quick: bool) -> tuple[list[dict], str | None, float, tuple[float, ...]]:
    """``(rows, error or None, seconds, load average before)`` of one bench script run with ``--rows``."""
    load = os.getloadavg()
    start = time.perf_counter()
    cmd = [sys.executable, str(script), "--rows"] + (["--quick"] if quick else [])
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=HERE.parent)
    seconds = time.perf_counter() - start
    rows = [json.loads(line[len(PREFIX):]) for line in proc.stdout.splitlines() if line.startswith(PREFIX)]
    error = None
    if proc.returncode != 0:
        tail = (proc.stderr.strip().splitlines() or ["(no output)"])[-1]
        error = f"exit {proc.returncode}: {tail}"
    elif not rows:
        error = "printed no rows (does it call benchrows.run(main, rows)?)"
    return rows, error, seconds, load


def _fmt(x: float | None) -> str:
    if x is None:
        return ""
    if x == 0 or 0.01 <= abs(x) < 1e5:
        return f"{x:.3g}" if abs(x) < 100 else f"{x:.0f}"
    return f"{x:.3g}"


def table(results: list[tuple[str, list[dict], float, tuple[float, ...]]]) -> list[str]:
    """Markdown table lines: bench, work, unit, camloop, peer, ratio, target, limit, share of it, load."""
    lines = ["| bench | work | unit | camloop | peer | ratio | target | physical limit | camloop / limit | load |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for name, rows, _, load in results:
        for r in rows:
            peer = "" if r["peer"] is None else f"{_fmt(r['peer'])} ({r['peer_name']})"
            ratio = "" if r["ratio"] is None else f"{r['ratio']:.2f}x"
            limit = "" if r["limit"] is None else f"{_fmt(r['limit'])} ({r['limit_basis']})"
            share = ""
            if r["limit"]:
                share = f"{r['camloop'] / r['limit'] if r['higher_is_better'] else r['limit'] / r['camloop']:.0%}"
            lines.append(f"| {name} | {r['work']} | {r['unit']} | {_fmt(r['camloop'])} | {peer} | {ratio} | "
                         f"{r['target'] or ''} | {limit} | {share} | {load[0]:.1f} |")
    return lines


def report(quick: bool, out: Path) -> int:
    info = machine()
    bandwidth = copy_bandwidth()
    scripts = sorted(HERE.glob("bench_*.py"))
    results, failures = [], []
    started = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    for script in scripts:
        print(f"benchmarks: {script.name} ...", file=sys.stderr, flush=True)
        rows, error, seconds, load = collect(script, quick)
        results.append((script.stem.removeprefix("bench_"), rows, seconds, load))
        if error:
            failures.append(f"{script.name}: {error}")
        print(f"benchmarks: {script.name}: {len(rows)} rows in {seconds:.0f} s", file=sys.stderr, flush=True)
    lines = table(results)
    print("\n".join(lines))
    for failure in failures:
        print(f"failed: {failure}")
    mem = f"{info['memory_gb']:.1f} GB" if info["memory_gb"] else "unknown"
    doc = [
        "# Benchmark results",
        "",
        f"Written by `benchmarks/run all{' --quick' if quick else ''}` on {started}"
        f"{' (quick mode: small sizes, noisier figures)' if quick else ''}.",
        "",
        f"Machine: {info['cpu']}, {info['cores']} cores ({info['usable_cores']} usable), {mem} memory, "
        f"{info['os']}, Python {info['python']}; numpy copy bandwidth {bandwidth / 1e9:.1f} GB/s (read + write). "
        f"Load average (1 min) at the start of each script in the last column: the machine may be shared, and "
        f"every figure is then a lower bound of what it can do.",
        "",
        "ratio = how many times better camloop is than the peer (> 1: camloop ahead; rates: camloop / peer, "
        "times and errors: peer / camloop). camloop / limit = the share of the physical bound reached.",
        "",
        *lines,
        "",
        "Seconds per script: " + ", ".join(f"{name} {seconds:.0f}" for name, _, seconds, _ in results) + ".",
    ]
    if failures:
        doc += ["", "Scripts that gave no figures:", ""] + [f"- {f}" for f in failures]
    out.write_text("\n".join(doc) + "\n")
    print(f"wrote {out}", file=sys.stderr)
    return 1 if failures else 0


def main() -> None:
    import argparse

    ap = argparse.ArgumentParser(description="Run every benchmarks/bench_*.py and write one table.")
    ap.add_argument("all", choices=["all"])
    ap.add_argument("--quick", action="store_true", help="small sizes: the whole table in a few minutes")
    ap.add_argument("--out", type=Path, default=HERE / "RESULTS.md")
    args = ap.parse_args()
    raise SystemExit(report(args.quick, args.out))


if __name__ == "__main__":
    main()
