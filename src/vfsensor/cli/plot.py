"""``vfsensor plot RESULT [--out FIG.png]``: residual, forces, detection and class over time."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("plot", help="figure of a result: residual, forces with their std band, detection, class",
                       description="Draws the residual, the contact forces with their uncertainty band and the "
                                   "detected contacts (isolated link, intentional or collision) of a result written "
                                   "by 'vfsensor estimate' or 'residual': a CSV, a Parquet file or a result bag.")
    p.add_argument("result", help="result CSV, Parquet file, or result bag (a ROS 2 bag folder or .mcap file)")
    p.add_argument("--out", help="figure file (PNG, PDF or SVG by suffix; default: RESULT with .png)")
    p.add_argument("--title", help="figure title (default: the result's file name)")
    p.add_argument("--scene", metavar="T,T,...",
                   help="instead, the robot and its force arrows in 3D at these times [s] from the result's start, "
                        "drawn from a result bag's /vfsensor/robot meshes, /tf_static, /tf and /vfsensor/contacts "
                        "(what Foxglove's 3D panel shows)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> None:
    from vfsensor.cli.common import floats
    from vfsensor.plot import save_plot

    times = list(floats(args.scene, "--scene")) if args.scene else None
    print(f"wrote {save_plot(args.result, args.out, args.title, scene=times)}")
