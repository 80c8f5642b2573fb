"""The paper's validation (Sect. V-A): Tables I-III and Fig. 3, beside the paper's numbers.

Each run holds the LWR (or the planar 3R arm) at a posture, loads it as the paper did and
estimates the forces at the known contact points through the sensor (``runs``).

Tables (keys of ``run_validation``):
    table1: single masses on links 4 and 7; reduced (3 x n) and full (6 x n) Jacobian.
    table2: masses on links 7 and 4 (the second hung at t = 4.9 s), eq. (11).
    table3: push on link 6: estimate with the true point vs the mean of 10 surface points
        within 10 cm of it.
    planar3r: Fig. 3, the planar 3R arm at (0, 0, pi/4).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from vfsensor.experiments.runs import hold_run, mean_force, run_sensor, setup
from vfsensor.model import RobotModel
from vfsensor.sim.agents import HangingMass, PointForce
from vfsensor.sim.sampling import surface_points

Array = NDArray[np.float64]
G = 9.81  # [m/s^2], MuJoCo's default gravity, as in the paper

PAPER_Q = np.array([0.0, np.pi / 2, -np.pi / 2, -np.pi / 4, np.pi / 2, 0.0, np.pi / 4])
POINT_LINK4 = np.array([-0.5414, -0.1414, 0.326])  # [m]
POINT_LINK7 = np.array([-0.7371, -0.3371, 0.326])
# The paper's own numbers (Tables I-III, Fig. 3), for the side-by-side comparison.
PAPER: dict[str, Any] = {
    "table1": [{"link": 4, "mass": 1.93, "fz_true": -18.93, "fz_reduced": -18.75, "fz_full": -4.46},
               {"link": 7, "mass": 1.93, "fz_true": -18.93, "fz_reduced": -18.91, "fz_full": -18.82}],
    "table2": [{"link": 4, "mass": 2.03, "fz_true": -19.91, "fz_est": -19.43},
               {"link": 7, "mass": 1.93, "fz_true": -18.93, "fz_est": -19.04}],
    "table3": {"f_true_point": [2.638, 82.621, 10.37], "f_mean_point": [2.613, 78.46, 10.16],
               "largest_component_error_pct": 5.03},
    "planar3r": {"f1_est": [0.0, -1.0], "f2_est": [0.0, 0.0]},
}
# Table III: the paper's configuration is not stated. Ours puts link 6 (the wrist sphere)
# next to the paper's contact point; the push is the paper's estimated force.
TABLE3_Q = np.array([0.306, 1.542, 0.355, -1.667, 0.4, 0.5, 0.0])
TABLE3_FORCE = np.array([2.638, 82.621, 10.37])  # [N]
TABLE3_LINK, TABLE3_DUMMIES, TABLE3_RADIUS, TABLE3_SEED = 6, 10, 0.10, 3
PLANAR_Q = np.array([0.0, 0.0, np.pi / 4])
PLANAR_F1 = (1, np.array([0.5, 0.0, 0.0]), np.array([-1.0, -1.0, 0.0]))  # link, point [m], force [N]
PLANAR_F2 = (2, np.array([1.5, 0.0, 0.0]), np.array([-1.0, 0.0, 0.0]))
LOAD_START = 0.5



# -- Tables I and II ------------------------------------------------------------------------
def table1(noise: str = "none", seed: int = 0, duration: float = 4.0, progress: bool = False) -> list[dict]:
    """Single masses (1.93 kg) on links 4 and 7: F_z with the reduced and the full Jacobian.

    The mass is hung at 0.5 s; the estimate is averaged over the last second.
    """
    sensor, model, tare = setup(noise, "lwr4", seed)
    rows = []
    for link, point in ((4, POINT_LINK4), (7, POINT_LINK7)):
        mass = 1.93
        rec = hold_run("lwr4", PAPER_Q, [HangingMass(link, point, mass, start=LOAD_START)], duration,
                        sensor, progress)
        last = (duration - 1.0, duration)
        reduced = mean_force(run_sensor(rec, model, [(link, point)], tare=tare), *last)
        # the full wrench's F_z as the paper gives it: the minimum-norm estimate, whose
        # unobserved part the sensor itself leaves out of the contact's force
        full = mean_force(run_sensor(rec, model, [(link, point)], tare=tare, full_wrench=True), *last, raw=True)
        rows.append({"link": link, "mass": mass, "fz_true": float(rec.array("f1_z")[-1]),
                     "fz_reduced": float(reduced[0, 2]), "fz_full": float(full[0, 2])})
    return rows


def table2(noise: str = "none", seed: int = 0, duration: float = 8.0, progress: bool = False) -> list[dict]:
    """1.93 kg on link 7 from 0.5 s, 2.03 kg on link 4 from 4.9 s: both forces by eq. (11)."""
    sensor, model, tare = setup(noise, "lwr4", seed)
    agents = [HangingMass(7, POINT_LINK7, 1.93, start=LOAD_START, label="f1"),
              HangingMass(4, POINT_LINK4, 2.03, start=4.9, label="f2")]
    rec = hold_run("lwr4", PAPER_Q, agents, duration, sensor, progress)
    forces = mean_force(run_sensor(rec, model, [(7, POINT_LINK7), (4, POINT_LINK4)], tare=tare),
                        duration - 1.0, duration)
    return [{"link": 4, "mass": 2.03, "fz_true": float(rec.array("f2_z")[-1]), "fz_est": float(forces[1, 2])},
            {"link": 7, "mass": 1.93, "fz_true": float(rec.array("f1_z")[-1]), "fz_est": float(forces[0, 2])}]


def table3_contact(robot: RobotModel | None = None) -> tuple[Array, Array]:
    """Table III's contact point [m] (on link 6's wrist sphere, facing the push) and the
    mean of the 10 dummy surface points within 10 cm of it, base frame, at TABLE3_Q."""
    robot = robot or RobotModel("lwr4")
    R, p = robot.link_placements(TABLE3_Q)
    sphere = next(s for s in robot.shapes if s.link == TABLE3_LINK and s.kind == "sphere")
    centre = R[TABLE3_LINK] @ sphere.placement[:3, 3] + p[TABLE3_LINK]
    point = centre - sphere.size[0] * TABLE3_FORCE / np.linalg.norm(TABLE3_FORCE)
    dummies, _ = surface_points(robot, TABLE3_Q, TABLE3_LINK, TABLE3_DUMMIES,
                                np.random.default_rng(TABLE3_SEED), near=point, radius=TABLE3_RADIUS)
    return point, dummies.mean(axis=0)


def table3(noise: str = "none", seed: int = 0, duration: float = 1.5, progress: bool = False) -> dict:
    """A push on link 6: the estimate with the true point vs with the dummy points' mean."""
    sensor, model, tare = setup(noise, "lwr4", seed)
    point, mean_point = table3_contact(model)
    rec = hold_run("lwr4", TABLE3_Q, [PointForce(TABLE3_LINK, point, TABLE3_FORCE, start=LOAD_START)],
                    duration, sensor, progress)
    last = (duration - 0.5, duration)
    f_true = mean_force(run_sensor(rec, model, [(TABLE3_LINK, point)], tare=tare), *last)
    f_mean = mean_force(run_sensor(rec, model, [(TABLE3_LINK, mean_point)], tare=tare), *last)
    j = int(np.argmax(np.abs(f_true[0])))
    error = abs(f_mean[0, j] - f_true[0, j]) / abs(f_true[0, j]) * 100.0
    return {"f_true_point": f_true[0].tolist(), "f_mean_point": f_mean[0].tolist(),
            "largest_component_error_pct": float(error)}


# -- Fig. 3 ---------------------------------------------------------------------------------
def planar3r(noise: str = "none", seed: int = 0, duration: float = 1.0, progress: bool = False) -> dict:
    """Fig. 3: F1 = (-1, -1) on link 1 and F2 = (-1, 0) on link 2 of the planar 3R arm at
    (0, 0, pi/4), each in its own run; the in-plane (x, y) estimates."""
    sensor, model, tare = setup(noise, "planar3r", seed)
    out = {}
    for key, (link, point, force) in (("f1_est", PLANAR_F1), ("f2_est", PLANAR_F2)):
        rec = hold_run("planar3r", PLANAR_Q, [PointForce(link, point, force, start=LOAD_START)], duration,
                        sensor, progress)
        f = mean_force(run_sensor(rec, model, [(link, point)], tare=tare), duration - 0.3, duration)
        out[key] = f[0, :2].tolist()
    return out


def run_validation(noise: str = "none", seed: int = 0, progress: bool = False) -> dict:
    """All tables: {"table1": [...], "table2": [...], "table3": {...}, "planar3r": {...}}."""
    return {"table1": table1(noise, seed, progress=progress), "table2": table2(noise, seed, progress=progress),
            "table3": table3(noise, seed, progress=progress), "planar3r": planar3r(noise, seed, progress=progress)}


def _dev(est: float, true: float) -> str:
    return f"{abs(est - true) / abs(true) * 100:6.2f}%" if true else "   -   "


def format_tables(results: dict) -> str:
    """Each table beside the paper's numbers, as plain text."""
    lines = ["Table I: single contacts, F_z [N] (ours | paper)",
             "link  mass   true     reduced J_L,c (dev)        full J_c (dev)"]
    for ours, paper in zip(results["table1"], PAPER["table1"]):
        lines.append(f"{ours['link']:>4}  {ours['mass']:.2f}  {ours['fz_true']:7.2f}  "
                     f"{ours['fz_reduced']:7.2f} {_dev(ours['fz_reduced'], ours['fz_true'])} | "
                     f"{paper['fz_reduced']:7.2f} {_dev(paper['fz_reduced'], paper['fz_true'])}  "
                     f"{ours['fz_full']:7.2f} {_dev(ours['fz_full'], ours['fz_true'])} | "
                     f"{paper['fz_full']:7.2f} {_dev(paper['fz_full'], paper['fz_true'])}")
    lines += ["", "Table II: double contact, F_z [N] (ours | paper)", "link  mass   true     estimate (dev)"]
    for ours, paper in zip(results["table2"], PAPER["table2"]):
        lines.append(f"{ours['link']:>4}  {ours['mass']:.2f}  {ours['fz_true']:7.2f}  "
                     f"{ours['fz_est']:7.2f} {_dev(ours['fz_est'], ours['fz_true'])} | "
                     f"{paper['fz_est']:7.2f} {_dev(paper['fz_est'], paper['fz_true'])}")
    t3, p3 = results["table3"], PAPER["table3"]
    point, mean_point = table3_contact()
    lines += ["", "Table III: push on link 6, true point vs mean of 10 surface points within 10 cm [N]",
              f"(q = {np.round(TABLE3_Q, 3).tolist()}, push {TABLE3_FORCE.tolist()} N at "
              f"{np.round(point, 3).tolist()} m; mean point {np.round(mean_point, 3).tolist()} m, "
              f"{np.linalg.norm(mean_point - point) * 100:.1f} cm away; paper: 4.6 cm)",
              "comp  true point  mean point  error   | paper: true point  mean point  error"]
    for j, axis in enumerate("xyz"):
        a, b = t3["f_true_point"][j], t3["f_mean_point"][j]
        pa, pb = p3["f_true_point"][j], p3["f_mean_point"][j]
        lines.append(f"  {axis}   {a:9.3f}  {b:9.3f}  {_dev(b, a)} | {pa:9.3f}  {pb:9.3f}  {_dev(pb, pa)}")
    lines.append(f"largest component error: {t3['largest_component_error_pct']:.2f}% "
                 f"(paper {p3['largest_component_error_pct']:.2f}%)")
    pr, pp = results["planar3r"], PAPER["planar3r"]
    lines += ["", "Fig. 3: planar 3R at (0, 0, pi/4), in-plane estimates [N] (ours | paper)",
              f"F1 = (-1, -1) on link 1 -> ({pr['f1_est'][0]:.4f}, {pr['f1_est'][1]:.4f}) | "
              f"({pp['f1_est'][0]:.0f}, {pp['f1_est'][1]:.0f})",
              f"F2 = (-1,  0) on link 2 -> ({pr['f2_est'][0]:.4f}, {pr['f2_est'][1]:.4f}) | "
              f"({pp['f2_est'][0]:.0f}, {pp['f2_est'][1]:.0f})"]
    return "\n".join(lines)

