"""``vfsensor validate [--noise none|realistic] [--json OUT.json]``: the paper's static
validation (Tables I-III, Fig. 3) in the MuJoCo world, beside the paper's numbers."""

from __future__ import annotations

import argparse
from pathlib import Path

NOISE = ("none", "realistic")  # vfsensor.experiments.runs.NOISE (the parser imports nothing heavy)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("validate", help="the paper's validation tables, simulated, beside the paper's numbers")
    p.add_argument("--noise", choices=NOISE, default="none",
                   help="none: ideal sensors and model; realistic: sensor noise and a perturbed model")
    p.add_argument("--seed", type=int, default=0, help="seed of the noise and of the model error")
    p.add_argument("--json", default=None, metavar="OUT.json", help="write the results as JSON")
    p.add_argument("--extended", action="store_true",
                   help="also run the moving-robot force tracking and the 25-event detection trial")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> None:
    import json

    from vfsensor.cli.common import check_json
    from vfsensor.experiments.detection import detection_trial
    from vfsensor.experiments.tables import format_tables, run_validation
    from vfsensor.experiments.tracking import dynamic_tracking

    if args.json is not None:  # before the minutes of work, not after
        check_json(args.json)
    results = run_validation(args.noise, args.seed, progress=True)
    print(format_tables(results))
    if args.extended:
        results["dynamic"] = dynamic_tracking(args.noise, args.seed, progress=True)
        results["detection"] = detection_trial(args.seed, noise=args.noise, progress=True)
        dyn, det = results["dynamic"], results["detection"]
        print(f"\nMoving robot, varying push on link 4: RMS error {dyn['rms_error_pct']:.2f}% of the peak "
              f"{dyn['peak_force']:.1f} N (observer lag alone {dyn['lag_error_pct']:.2f}%)")
        print(f"Detection, {det['touches']} touches + {det['collisions']} collisions: missed {det['missed']} "
              f"({det['missed_detectable']} above threshold), false alarms {det['false_alarms']}, "
              f"classification {det['classification_accuracy'] * 100:.0f}%, isolation exact "
              f"{det['isolation_exact'] * 100:.0f}%, delay touch {det['delay_touch_ms'][0]:.1f} ms, "
              f"collision {det['delay_collision_ms'][0]:.1f} ms")
    if args.json:
        path = Path(args.json)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(results, indent=2) + "\n")
        print(f"wrote {path}")
