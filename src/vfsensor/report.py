"""Figures and scores of the control experiments (the paper's Figs. 11 and 13)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from numpy.typing import NDArray

from vfsensor.experiments.control import Run

Array = NDArray[np.float64]
CONTACT_FORCE = 2.0  # [N] a hand is scored as in contact above this true force


def _in_contact(run: Run, label: str) -> NDArray[np.bool_]:
    return np.linalg.norm(run.array("true_force", label), axis=1) > CONTACT_FORCE


def force_errors(run: Run, reference: str = "true_force") -> tuple[Array, float]:
    """Force error norms [N] over the samples in contact, and the peak true force [N].

    ``reference``: "true_force", or "seen_force" for the part of it the residual can see
    (the estimate can recover no more: the rest does no work on the joints).
    """
    errors, peak = [], 0.0
    for hand in run.hands:
        mask = _in_contact(run, hand.label)
        true, est = run.array(reference, hand.label), run.array("force", hand.label)
        if reference != "true_force":
            mask &= np.isfinite(true).all(axis=1)
        est = np.where(np.isnan(est), 0.0, est)  # a contact not reported counts as zero force
        errors.append(np.linalg.norm(est[mask] - true[mask], axis=1))
        peak = max(peak, float(np.linalg.norm(run.array("true_force", hand.label), axis=1).max()))
    return np.concatenate(errors), peak


def localization_errors(run: Run) -> Array:
    """Distances [m] between located and true contact points, samples in contact."""
    out = []
    for hand in run.hands:
        mask = _in_contact(run, hand.label)
        d = np.linalg.norm(run.array("point", hand.label) - run.array("true_point", hand.label), axis=1)[mask]
        out.append(d[np.isfinite(d)])
    return np.concatenate(out)


def single_scores(run: Run, k_p: float = 350.0) -> dict[str, float]:
    """Return and balance figures of the single-contact experiment."""
    hand = run.hands[0]
    t, err, true = run.array("t"), run.array("error", hand.label), run.array("true_force", hand.label)
    steady = (t > hand.end - 0.6) & (t < hand.end - 0.35)  # the force has been flat for > 1.5 s
    # at equilibrium the virtual spring holds the human force: |p_c - p_d| = |F| / k_p
    spring = np.linalg.norm(err[steady], axis=1)
    expected = np.linalg.norm(true[steady], axis=1) / k_p
    moved = err[steady].mean(axis=0)
    q_d = run.q_d if run.q_d is not None else run.array("q")[0]
    return {
        "return_error_mm": float(np.linalg.norm(err[-1]) * 1e3),
        "posture_error_rad": float(np.abs(run.array("q")[-1] - q_d).max()),
        "steady_error_pct": float(np.abs(spring - expected).mean() / expected.mean() * 100),
        "displacement_mm": float(np.linalg.norm(moved) * 1e3),
        "displacement_alignment": float(moved @ true[steady].mean(axis=0)
                                        / (np.linalg.norm(moved) * np.linalg.norm(true[steady].mean(axis=0)))),
    }


def _smooth(x: Array, samples: int) -> Array:
    """Moving average over ``samples`` rows (NaN-free input)."""
    kernel = np.ones(samples) / samples
    return np.column_stack([np.convolve(x[:, j], kernel, mode="same") for j in range(x.shape[1])])


def double_scores(run: Run, k_p: float = 350.0) -> dict[str, float]:
    """How much the first contact point moves when the second comes and goes (eq. (16)).

    ``first_contact_shift_mm``: the largest displacement of the first contact point from
    0.3 s before to 1 s after the second contact starts and ends (and before the first
    hand lets go).
    ``first_contact_shift_from_equilibrium_mm``: the same, measured from the equilibrium
    the first hand's own estimated force sets (p_c - p_d = F1^ / k_p), so that a change of
    that force meanwhile does not count: what the second task alone disturbs.
    """
    first, second = run.hands
    t, err = run.array("t"), run.array("error", first.label)
    force = np.nan_to_num(run.array("force", first.label))
    offset = err - _smooth(force, 50) / k_p
    shifts, raw = [], []
    last = first.end - 0.35  # before the first hand starts letting go
    for event in (second.start, second.end):
        window = (t >= event - 0.3) & (t <= min(event + 1.0, last))
        ref = np.searchsorted(t, event - 0.3)
        shifts.append(float(np.nanmax(np.linalg.norm(offset[window] - offset[ref], axis=1))))
        raw.append(float(np.nanmax(np.linalg.norm(err[window] - err[ref], axis=1))))
    return {"first_contact_shift_mm": max(raw) * 1e3, "first_contact_shift_from_equilibrium_mm": max(shifts) * 1e3,
            "first_contact_return_error_mm": float(np.linalg.norm(err[-1]) * 1e3)}


def summary(single: Run, double: Run) -> dict[str, Any]:
    """The demo's summary.json."""
    errors, peaks = zip(*(force_errors(r) for r in (single, double)))
    rms = [float(np.sqrt(np.mean(e**2)) / p * 100) for e, p in zip(errors, peaks)]
    seen = np.concatenate([force_errors(r, "seen_force")[0] for r in (single, double)])
    loc = np.concatenate([localization_errors(single), localization_errors(double)])
    return {
        "single": single_scores(single) | {"force_rms_error_pct": rms[0]},
        "double": double_scores(double) | {"force_rms_error_pct": rms[1]},
        "force_rms_error_pct": float(np.sqrt(np.mean(np.concatenate(errors) ** 2)) / max(peaks) * 100),
        "force_rms_error_observable_pct": float(np.sqrt(np.mean(seen**2)) / max(peaks) * 100),
        "localization_median_mm": float(np.median(loc) * 1e3) if loc.size else float("nan"),
        "localization_p95_mm": float(np.percentile(loc, 95) * 1e3) if loc.size else float("nan"),
    }


AXES = (("x", "tab:red"), ("y", "tab:green"), ("z", "tab:blue"))  # one colour per base-frame axis


def _xyz(ax: Any, t: Array, values: Array, style: str = "-") -> None:
    """Plot the x, y, z columns of ``values`` (N, 3) against ``t`` (N,), one colour per axis."""
    for j, (_, color) in enumerate(AXES):
        ax.plot(t, values[:, j], style, color=color, lw=1.2)


def _legend_right(ax: Any, handles: list[Any], title: str | None = None) -> None:
    """A legend beside the panel, right of its axes, so that it never covers the data."""
    ax.legend(handles=handles, title=title, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7,
              title_fontsize=7, frameon=False, borderaxespad=0.0, handlelength=2.4)


def _axis_handles() -> list[Any]:
    from matplotlib.lines import Line2D

    return [Line2D([], [], color=color, lw=2, label=f"{name} (base frame)") for name, color in AXES]


def plot_run(run: Run, path: Path, title: str) -> Path:
    """Save :func:`run_figure` as a PNG at ``path`` and return ``path``."""
    fig = run_figure(run, title)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def run_figure(run: Run, title: str) -> Any:
    """The figure of a control experiment: residual, force per contact, contact-point motion.

    Panels, top to bottom, against time t [s]:

    * the residual r_j of every joint [Nm] (the estimated external joint torque), with the
      true external torque tau_ext that MuJoCo applied (black dotted);
    * per contact k, its force [N] in the robot's base frame, one colour per axis (x red,
      y green, z blue): the estimate F^ (solid), the true force F the hand applied (dashed)
      and P F, the part of F the residual can observe at that point (dotted): P projects on
      the force directions that do work on the joints, so P F is the most any estimate from
      the residual can recover, and F^ follows P F where it departs from F;
    * p_c - p_d [mm], base frame: how far each contact point has moved from where the
      admittance controller latched it when the contact began (contact 1 solid, 2 dashed).

    Every legend stands right of its panel, off the data.

    Args:
        run: the recorded experiment.
        title: figure title.

    Returns:
        The matplotlib Figure (one Axes per panel, top to bottom).
    """
    from matplotlib.lines import Line2D

    t = run.array("t")
    rows = 2 + len(run.hands)
    fig, axes = plt.subplots(rows, 1, figsize=(10, 2.3 * rows), sharex=True, constrained_layout=True)
    residual = run.array("residual")
    cycle = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for j in range(residual.shape[1]):
        axes[0].plot(t, residual[:, j], lw=1, color=cycle[j % len(cycle)])
    axes[0].plot(t, run.array("tau_ext"), "k:", lw=0.6)
    axes[0].set_ylabel("residual r [Nm]")
    _legend_right(axes[0], [Line2D([], [], color=cycle[j % len(cycle)], lw=2, label=f"r{j + 1}: joint {j + 1}")
                            for j in range(residual.shape[1])]
                  + [Line2D([], [], color="k", ls=":", lw=1, label="tau_ext: true\nexternal torque")],
                  "estimated external torque")
    styles = [Line2D([], [], color="0.3", ls="-", lw=1.2, label="F^: estimate"),
              Line2D([], [], color="0.3", ls="--", lw=1.2, label="F: true force"),
              Line2D([], [], color="0.3", ls=":", lw=1.2, label="PF: observable\npart of F")]
    for k, hand in enumerate(run.hands):
        ax = axes[1 + k]
        _xyz(ax, t, run.array("force", hand.label), "-")
        _xyz(ax, t, run.array("true_force", hand.label), "--")
        _xyz(ax, t, run.array("seen_force", hand.label), ":")  # the part the residual sees
        ax.set_ylabel(f"contact {k + 1}, link {hand.link}\nforce [N]")
        _legend_right(ax, styles + _axis_handles(), f"force on link {hand.link}")
    for k, hand in enumerate(run.hands):
        err = run.array("error", hand.label) * 1e3
        _xyz(axes[-1], t, err, "-" if k == 0 else "--")
    axes[-1].set_ylabel("p_c - p_d [mm]")
    axes[-1].set_xlabel("t [s]")
    contacts = [Line2D([], [], color="0.3", ls="-" if k == 0 else "--", lw=1.2,
                       label=f"contact {k + 1} (link {hand.link})") for k, hand in enumerate(run.hands)]
    _legend_right(axes[-1], contacts + _axis_handles(), "contact point moved\nfrom where latched")
    fig.suptitle(f"{title}\nforces and displacements in the robot's base frame")
    return fig


def camera_views(single: Run, double: Run, out: Path) -> list[Path]:
    """Figs. 10 and 12: the kept camera frames, robot filtered out, contacts marked.

    Args:
        single, double: the two experiments (a run without camera frames adds none).
        out: output folder.

    Returns:
        The PNGs written, ``camera_<run>_<k>.png``.
    """
    from vfsensor.model import RobotModel
    from vfsensor.perception.figure import plot_perception
    from vfsensor.perception.pipeline import DepthPerception

    paths: list[Path] = []
    for name, run in (("single", single), ("double", double)):
        if run.camera is None:
            continue
        perception = DepthPerception(RobotModel("lwr4"), run.camera)
        for k, (t, q, depth, truth) in enumerate(run.frames):
            contacts = perception.process(q, depth)
            path = out / f"camera_{name}_{k + 1}.png"
            title = f"{name} contact, t = {t:.2f} s"
            paths.append(plot_perception(path, run.camera, depth, perception.last, contacts, truth, title))
        perception.close()
    return paths
