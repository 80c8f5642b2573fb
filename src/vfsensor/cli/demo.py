"""``vfsensor demo --out DIR``: the paper's two control experiments, closed loop in MuJoCo."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="the main job: admittance control from estimated contact forces, "
                                    "single and double contact, figures and summary.json")
    p.add_argument("--out", required=True, help="output folder for figures and summary.json")
    p.add_argument("--tracker", action="store_true",
                   help="contact points from a hand tracker instead of the simulated Kinect")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> None:
    import json

    from vfsensor import report
    from vfsensor.cli.common import check_writable
    from vfsensor.errors import OutputError
    from vfsensor.experiments.control import double_contact, single_contact
    from vfsensor.io.bag import BagWriter
    from vfsensor.model import RobotModel

    out = Path(args.out)
    check_writable(out / "summary.json", "--out")
    if out.exists() and not out.is_dir():
        raise OutputError(f"cannot write --out {out}: it is a file; give a folder")
    out.mkdir(parents=True, exist_ok=True)
    camera = not args.tracker
    robot = RobotModel("lwr4")
    # each run also as a ROS 2 bag (MCAP) that Foxglove opens: the robot moving, its force arrows
    with BagWriter(out / "single_contact", robot) as bag:
        single = single_contact(camera=camera, progress=True, record=bag.write)
    with BagWriter(out / "double_contact", robot) as bag:
        double = double_contact(camera=camera, progress=True, record=bag.write)
    summary = report.summary(single, double)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    report.plot_run(single, out / "single_contact.png", "Single contact on link 3 (cf. Fig. 11)")
    report.plot_run(double, out / "double_contact.png", "Contacts on links 6 and 3, eq. (16) (cf. Fig. 13)")
    figures = report.camera_views(single, double, out)
    s, d = summary["single"], summary["double"]
    print(f"single contact (link 3): moved {s['displacement_mm']:.1f} mm along the force "
          f"(alignment {s['displacement_alignment']:.2f}), spring balance error {s['steady_error_pct']:.1f}%, "
          f"returned to {s['return_error_mm']:.2f} mm of p_d, posture error {s['posture_error_rad']:.4f} rad")
    print(f"double contact (links 6, 3): first contact moved {d['first_contact_shift_mm']:.1f} mm when the "
          f"second came and went, returned to {d['first_contact_return_error_mm']:.2f} mm")
    print(f"force RMS error {summary['force_rms_error_pct']:.1f}% of peak; contact localization median "
          f"{summary['localization_median_mm']:.1f} mm (95%: {summary['localization_p95_mm']:.1f} mm)")
    print(f"wrote {out / 'summary.json'}, single_contact.png, double_contact.png, the bags single_contact/ "
          "and double_contact/ (MCAP: open in Foxglove)"
          + "".join(f", {f.name}" for f in figures))
