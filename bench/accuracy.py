"""Localization accuracy and self-filter quality on simulated noisy Kinect frames.

``python bench/accuracy.py [EPISODES] [--figure DIR] [--seed S] [--out FILE]``: EPISODES
(default 10) episodes of 1.5 s each with one hand (scene seed S + 1, default S = 100), and
as many with two hands (seed S + 2), touching random points of links
3..7; contact point error against MuJoCo's true contact point (median, 95th percentile),
link right, with tracker hands (exact palm centres, and with 5 mm of tracker noise) and
with hands found in the depth image (nominal palm radius 4.5 cm = the simulated palm's,
a wrong nominal 4.0 cm, and a free radius); robot pixels left and hand pixels removed by
the self-filter (segmentation as ground truth). The figures are printed as JSON and, with
``--out``, written to FILE.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from vfsensor.model import RobotModel
from vfsensor.perception.figure import plot_perception
from vfsensor.perception.pipeline import DepthPerception
from vfsensor.sim.hands import simulate_touches


def evaluate(hands: int, episodes: int, seed: int, figure: Path | None = None) -> dict[str, float]:
    robot = RobotModel("lwr4")
    frames = simulate_touches(seed=seed, duration=1.5 * episodes, hands=hands, progress=True)
    perception = DepthPerception(robot, frames[0].camera)
    variants = {"depth_palm40mm": DepthPerception(robot, frames[0].camera, human_kw={"palm_radius": 0.04}),
                "depth_free_radius": DepthPerception(robot, frames[0].camera, human_kw={"palm_radius": None})}
    rng = np.random.default_rng(seed)
    keys = ("tracker", "tracker_noise5mm", "depth", *variants)
    err: dict[str, list[float]] = {k: [] for k in keys}
    link: dict[str, list[bool]] = {k: [] for k in keys}
    pixels = np.zeros(4)
    false = {k: 0 for k in keys}  # reported contacts with no true contact within 3 cm
    drawn = False
    for f in frames:
        tracked = perception.process(f.q, f.depth, f.hands)
        noisy_hands = f.hands + rng.normal(0.0, 0.005, f.hands.shape)
        tracked_noisy = perception.process(f.q, f.depth, noisy_hands)
        others = {k: p.process(f.q, f.depth) for k, p in variants.items()}
        found = perception.process(f.q, f.depth)
        assert perception.last.filter is not None  # depth-only processing ran the self-filter
        mask = perception.last.filter.robot
        robot_px, hand_px = (f.link >= 0) & (f.depth > 0), (f.hand > 0) & (f.depth > 0)
        pixels += [(robot_px & ~mask).sum(), robot_px.sum(), (hand_px & mask).sum(), hand_px.sum()]
        touching = np.flatnonzero(f.truth_link > 0)
        true_points = f.truth_point[touching]
        for key, contacts in (("tracker", tracked), ("tracker_noise5mm", tracked_noisy), ("depth", found),
                              *others.items()):
            false[key] += sum(not np.any(np.linalg.norm(true_points - c.point, axis=1) < 0.03) for c in contacts)
        for k in touching:
            truth = f.truth_point[k]
            for key, contacts, hand in (("tracker", tracked, f.hands[k]), ("tracker_noise5mm", tracked_noisy,
                                                                           noisy_hands[k])):
                mine = [c for c in contacts if np.array_equal(c.source, hand)]
                err[key].append(float(np.linalg.norm(mine[0].point - truth)) if mine else np.inf)
                link[key].append(bool(mine) and mine[0].link == f.truth_link[k])
            for key, contacts in (("depth", found), *others.items()):
                near = min(contacts, key=lambda c: np.linalg.norm(c.point - truth)) if contacts else None
                err[key].append(float(np.linalg.norm(near.point - truth)) if near else np.inf)
                link[key].append(near is not None and near.link == f.truth_link[k])
        if figure is not None and not drawn and len(touching) == hands and f.t % 1.5 > 0.8:
            plot_perception(figure / f"perception_{hands}hand.png", f.camera, f.depth, perception.last, found,
                            truth=f.truth_point,
                            title=f"{hands} hand(s): robot filtered (grey), human points (orange), "
                                  "contacts (o), truth (x)")
            drawn = True
    perception.close()
    for p in variants.values():
        p.close()
    out: dict[str, float] = {"frames": len(frames), "contacts": len(err["tracker"])}
    for key in keys:
        e = np.array(err[key])
        out |= {f"{key}_median_mm": 1e3 * float(np.median(e)),
                f"{key}_p95_mm": 1e3 * float(np.percentile(e, 95, method="nearest")),
                f"{key}_link_right": float(np.mean(link[key])), f"{key}_missed": float(np.mean(~np.isfinite(e))),
                f"{key}_false_contacts_per_frame": false[key] / len(frames)}
    out |= {"robot_pixels_unfiltered_pct": 100 * pixels[0] / pixels[1],
            "hand_pixels_removed_pct": 100 * pixels[2] / pixels[3]}
    return out


if __name__ == "__main__":
    args = sys.argv[1:]
    options: dict[str, str] = {}
    for name in ("--figure", "--seed", "--out"):
        if name in args:
            i = args.index(name)
            options[name] = args[i + 1]
            del args[i: i + 2]
    fig_dir = Path(options["--figure"]) if "--figure" in options else None
    if fig_dir is not None:
        fig_dir.mkdir(parents=True, exist_ok=True)
    episodes = int(args[0]) if args else 10
    base = int(options.get("--seed", 100))
    results = {f"{h}_hand": evaluate(h, episodes, seed=base + h, figure=fig_dir) for h in (1, 2)}
    text = json.dumps(results, indent=2)
    print(text)
    if "--out" in options:
        Path(options["--out"]).write_text(text + "\n")
