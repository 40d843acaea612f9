"""Slerp throughput: pipeline.geometry.quaternions.slerp against scipy.spatial.transform.Slerp.

One pair of end rotations, many interpolation parameters t (the camera-path case). Prints the
samples/s of both, the ratio, and how close ours is to memory bandwidth: the least traffic a slerp
can cause (read t, 8 B, write a quaternion, 32 B) over its time, against the bandwidth of a plain
numpy copy measured here in the same process.

    .venv/bin/python benchmarks/bench_slerp.py [--samples 1000000] [--repeats 9]
"""
from __future__ import annotations

import argparse
import time

import benchrows
import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from pipeline.geometry.quaternions import slerp


def timed(fn, repeats: int) -> tuple[float, float]:
    """(best, median) wall time in seconds of ``fn()`` after one warm-up call."""
    fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times), float(np.median(times))


def parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=1_000_000)
    parser.add_argument("--repeats", type=int, default=9)
    return parser


def measure(args: argparse.Namespace) -> dict:
    """Best and median seconds of ours and scipy's, the copy bandwidth and the agreement."""
    rng = np.random.default_rng(0)
    ends = Rotation.random(2, rng=rng)
    q0, q1 = ends.as_quat()[:, [3, 0, 1, 2]]  # scipy is scalar last, ours scalar first
    t = rng.random(args.samples)

    scipy_slerp = Slerp([0.0, 1.0], ends)
    ours = slerp(q0, q1, t)
    theirs = scipy_slerp(t).as_quat()[:, [3, 0, 1, 2]]
    disagreement = np.minimum(np.abs(ours - theirs).max(1), np.abs(ours + theirs).max(1)).max()
    unit_error = np.abs(np.linalg.norm(ours, axis=1) - 1.0).max()

    ours_best, ours_median = timed(lambda: slerp(q0, q1, t), args.repeats)
    scipy_best, scipy_median = timed(lambda: scipy_slerp(t), max(3, args.repeats // 3))

    # Memory bandwidth of this machine as numpy sees it: copy an array the size of our output.
    src = np.random.default_rng(1).random(4 * args.samples)
    dst = np.empty_like(src)
    copy_best, _ = timed(lambda: np.copyto(dst, src), args.repeats)
    copy_bandwidth = 2 * src.nbytes / copy_best  # read + write
    least_bytes = args.samples * (t.itemsize + 4 * 8)
    return dict(ours_best=ours_best, ours_median=ours_median, scipy_best=scipy_best, scipy_median=scipy_median,
                copy_bandwidth=copy_bandwidth, least_bytes=least_bytes, disagreement=disagreement,
                unit_error=unit_error)


def rows(quick: bool = False) -> list[dict]:
    args = parser().parse_args(["--samples", "200000" if quick else "1000000", "--repeats", "5" if quick else "9"])
    m = measure(args)
    n = args.samples
    return [benchrows.row(f"slerp, {n:,} values of t", "M samples/s", n / m["ours_best"] / 1e6,
                          peer=n / m["scipy_best"] / 1e6, peer_name="scipy Slerp",
                          limit=benchrows.copy_bandwidth() / (m["least_bytes"] / n) / 1e6,
                          limit_basis=f"copy bandwidth / {m['least_bytes'] / n:.0f} B per sample")]


def main() -> None:
    args = parser().parse_args()
    m = measure(args)
    ours_best, ours_median, scipy_best, scipy_median = (m[k] for k in ("ours_best", "ours_median", "scipy_best",
                                                                      "scipy_median"))
    copy_bandwidth, least_bytes = m["copy_bandwidth"], m["least_bytes"]
    disagreement, unit_error = m["disagreement"], m["unit_error"]
    ours_bandwidth = least_bytes / ours_best

    print(f"slerp of one pair of rotations at {args.samples:,} values of t (best of {args.repeats})")
    print(f"  max |ours - scipy| (as rotations): {disagreement:.2e}; max | |q| - 1 |: {unit_error:.2e}")
    print(f"  pipeline.geometry.quaternions.slerp : {args.samples / ours_best / 1e6:8.2f} M samples/s "
          f"({ours_best * 1e3:.1f} ms best, {ours_median * 1e3:.1f} ms median)")
    print(f"  scipy Slerp              : {args.samples / scipy_best / 1e6:8.2f} M samples/s "
          f"({scipy_best * 1e3:.1f} ms best, {scipy_median * 1e3:.1f} ms median)")
    print(f"  ratio ours / scipy       : {scipy_best / ours_best:8.1f}x (medians: {scipy_median / ours_median:.1f}x)")
    print(f"  numpy copy bandwidth     : {copy_bandwidth / 1e9:8.2f} GB/s")
    print(f"  ours, least traffic      : {ours_bandwidth / 1e9:8.2f} GB/s "
          f"({least_bytes / args.samples:.0f} B/sample) = {ours_bandwidth / copy_bandwidth:.0%} of copy "
          f"bandwidth, i.e. {copy_bandwidth / ours_bandwidth:.1f}x from the memory bound")


if __name__ == "__main__":
    benchrows.run(main, rows)
