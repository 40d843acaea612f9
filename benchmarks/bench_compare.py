"""Wall time of `camloop compare` on the 60-frame default sequence, the whole command as a user runs it.

The sequence is rendered once into a temporary folder (`camloop render` of assets/default/scene.yaml,
default options) unless --sequence names one. Each round runs `python -m pipeline compare SEQ --out DIR`
in a fresh process (imports, set-up, 60 frames, 3 frame pictures and the sequence picture, report
files) and records its wall time, its CPU time (user + system, all threads) and the phases from
report.json's timings_s. The best round is reported, with the load average, which says how much
of the machine the run had. With --against OTHER_CHECKOUT the same command of that checkout (e.g.
the code before a change) runs in alternate rounds, so both see the same machine.

    benchmarks/run bench_compare.py [--rounds 3] [--sequence SEQ_DIR] [--against OTHER_CHECKOUT]

Target (issue 14): <= 5 s wall.
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import benchrows

REPO = Path(__file__).resolve().parents[1]


def _env(repo: Path = REPO) -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(repo), "PYOPENGL_PLATFORM": "osmesa"}


def _render(out: Path, frames: int | None = None) -> Path:
    seq = out / "default"
    subprocess.run([sys.executable, "-m", "pipeline", "render", str(REPO / "assets" / "default" / "scene.yaml"),
                    "--out", str(seq), *(["--frames", str(frames)] if frames else [])],
                   check=True, env=_env(), capture_output=True)
    return seq


def _compare_once(seq: Path, out: Path, repo: Path = REPO) -> dict[str, float]:
    """One `camloop compare` of ``repo``'s code in a child process: wall, CPU (user + sys of the child)
    and its phases."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "pipeline", "compare", str(seq), "--out", str(out)],
                          env=_env(repo), capture_output=True, text=True, cwd=repo)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise SystemExit(f"camloop compare failed:\n{proc.stderr}")
    timings = json.loads((out / "report.json").read_text())["timings_s"]
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"wall": wall, "cpu": cpu, **{k: float(v) for k, v in timings.items()}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rounds", type=int, default=3, help="runs of the command (best of)")
    parser.add_argument("--sequence", type=Path, help="a rendered default sequence (else rendered here)")
    parser.add_argument("--against", type=Path, help="another checkout of camloop, run in alternate rounds")
    args = parser.parse_args()
    repos = {"this checkout": REPO} | ({f"against {args.against}": args.against.resolve()} if args.against else {})
    runs: dict[str, list[dict[str, float]]] = {name: [] for name in repos}
    with tempfile.TemporaryDirectory(prefix="camloop-bench-compare-") as tmp:
        seq = args.sequence or _render(Path(tmp))
        for repo in repos.values():
            _compare_once(seq, Path(tmp) / "warm", repo)     # numba's on-disk cache, the OS file cache
        for k in range(args.rounds):
            for name, repo in repos.items():
                r = _compare_once(seq, Path(tmp) / f"out{k}", repo)
                runs[name].append(r)
                print(f"  round {k + 1}, {name}: {r['wall']:.2f} s wall, {r['cpu']:.2f} s CPU, "
                      f"load average {os.getloadavg()[0]:.2f}")
    for name, rs in runs.items():
        best = min(rs, key=lambda r: r["wall"])
        phases = ", ".join(f"{k} {best[k]:.2f}" for k in ("setup", "frames", "pictures") if k in best)
        print(f"camloop compare ({name}), {seq.name} sequence: best {best['wall']:.2f} s wall "
              f"({best['cpu']:.2f} s CPU over {os.cpu_count()} cores); phases (s): {phases}; target <= 5 s")


def rows(quick: bool = False) -> list[dict]:
    frames, rounds = (12, 1) if quick else (60, 3)
    with tempfile.TemporaryDirectory(prefix="camloop-bench-compare-") as tmp:
        seq = _render(Path(tmp), frames if quick else None)
        _compare_once(seq, Path(tmp) / "warm")
        best = min((_compare_once(seq, Path(tmp) / f"out{k}") for k in range(rounds)), key=lambda r: r["wall"])
    return [benchrows.row(f"camloop compare, default sequence of {frames} frames (whole command)", "s wall",
                          best["wall"], higher_is_better=False, target="<= 5 s at 60 frames")]


if __name__ == "__main__":
    benchrows.run(main, rows)
