"""`camloop export SEQ_DIR --format replica --out DIR`: a sequence in another tool's folder layout.

replica: results/frame%06d.jpg, results/depth%06d.png (metres x 6553.5), traj.txt (camera-to-world,
row-major 4x4 per line), nice_slam.yaml and splatam.yaml: the layout NICE-SLAM's and SplaTAM's Replica
loaders read (docs/CONVENTIONS.md "Replica export").
"""
from __future__ import annotations

import argparse
import sys

from pipeline.formats.replica import JPEG_QUALITY

FORMATS = ("replica",)


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("export", help="write a sequence in another tool's layout (Replica for NICE-SLAM, SplaTAM)",
                            description=__doc__)
    parser.add_argument("sequence", metavar="SEQ_DIR", help="camloop sequence folder")
    parser.add_argument("--format", required=True, choices=FORMATS, help="target layout")
    parser.add_argument("--out", required=True, metavar="DIR", help="output folder")
    parser.add_argument("--jpeg-quality", type=int, default=JPEG_QUALITY, metavar="Q",
                        help="JPEG quality of the colour frames, 1-100")
    parser.add_argument("--overwrite", action="store_true", help="replace a previous camloop export in DIR")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pipeline.formats.replica import export_replica

    record = export_replica(args.sequence, args.out, overwrite=args.overwrite, jpeg_quality=args.jpeg_quality,
                            progress=True)
    if record["depth_dropped_pixels"]:
        print(f"camloop: {record['depth_dropped_pixels']} depth pixels beyond 10 m (Replica's 16-bit limit) "
              "written as 0", file=sys.stderr)
    print(f"camloop: wrote {args.out}", file=sys.stderr)
    return 0
