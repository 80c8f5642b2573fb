"""``vfsensor localize REC_DIR --robot R [--hands hands.csv] --out OUT.csv``: contact points
of a depth recording (t, n_contacts, c{k}_link, c{k}_x/_y/_z [m], base frame)."""

from __future__ import annotations

import argparse

from vfsensor.cli.common import add_calibration, add_robot, inputs, load_calibration, load_robot, prepare_output


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("localize", help="contact points on the robot from a depth-camera recording")
    p.add_argument("recording", help="recording folder (camera.json, frames.csv, depth files)")
    add_robot(p)
    add_calibration(p)
    p.add_argument("--hands", help="tracked hand positions CSV (t, h1_x..h1_z[, h2_x..h2_z]); "
                                   "default: the recording's hands.csv if --use-tracker, else found in the depth")
    p.add_argument("--use-tracker", action="store_true", help="use the recording's own hands.csv")
    p.add_argument("--max-distance", type=float, default=0.07,
                   help="contact distance threshold [m] of hand positions (palm centres) and human points "
                        "(default 0.07)")
    p.add_argument("--out", required=True,
                   help="output table (.csv or .parquet): t, n_contacts, c{k}_link, c{k}_x, c{k}_y, c{k}_z")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> None:
    import numpy as np

    from vfsensor.io.recording import read_recording
    from vfsensor.io.table import write_table
    from vfsensor.perception.pipeline import DepthPerception
    from vfsensor.progress import bar

    prepare_output(args, bag=False)
    robot = load_robot(args)
    load_calibration(args, robot)  # (a camera locates by geometry alone: refused only if for another robot)
    rec = read_recording(args.recording, robot.n, hands=args.hands)
    use_hands = rec.hands is not None and (args.hands is not None or args.use_tracker)
    perception = DepthPerception(robot, rec.camera, max_distance=args.max_distance)
    rows = []
    try:
        for i in bar(range(len(rec)), "localize", True):
            hands = rec.hands[i] if use_hands and rec.hands is not None else None
            rows.append(perception.process(rec.q[i], rec.depth(i), hands))
    finally:
        perception.close()
    k = max([len(r) for r in rows] + [1])
    cols: dict[str, np.ndarray] = {"t": rec.t, "n_contacts": np.array([len(r) for r in rows])}
    for j in range(k):
        cols[f"c{j + 1}_link"] = np.array([r[j].link if j < len(r) else np.nan for r in rows], dtype=float)
        for a, axis in enumerate("xyz"):
            cols[f"c{j + 1}_{axis}"] = np.array([r[j].point[a] if j < len(r) else np.nan for r in rows])
    write_table(args.out, cols, inputs=inputs(args))
    print(f"wrote {len(rows)} frames to {args.out}: contacts located in {sum(1 for r in rows if r)}")
