"""Calibration from free motion: the robot as it is, not as its URDF says, and the
residual's spread that sets the detection thresholds.

A minute of free motion (nothing touching the robot) gives, at every sample, the measured
torque and the URDF model's inverse dynamics. Their difference is what the model misses:

    k * tau_m = tau_URDF(q, dq, ddq) + Y(q, dq, ddq) dpi + f_v dq + f_c tanh(dq / eps) + o + I_r ddq

with Y the joint torque regressor of the links' inertial parameters (Pinocchio's
``computeJointTorqueRegressor``) and dpi their corrections (the last link's include the
payload: a tool the URDF lacks, or a hand it carries and the robot does not), f_v, f_c the
viscous and Coulomb friction, o a torque offset (sensor bias) per joint, and, for a
motor-current robot, k the torque scale and I_r the rotor inertia per joint. All enter
linearly: one bounded, regularized least-squares fit (``scipy.optimize.lsq_linear``) with a
Gaussian prior toward the URDF (each link's parameters within about 20 %, the payload
within the robot's size), so that a short recording does not overfit: directions the motion
does not excite stay at the URDF (the fit lives in the space of the identifiable, base,
parameters). Every fitted link is physically consistent (positive mass, a realizable
inertia: its 4x4 pseudo-inertia positive semi-definite), and the fit is checked on the
last quarter of the recording, which it does not see.

The calibrated observer's residual over the recording is then the model error that is
left; its spread per joint, as a function of speed, acceleration and rest, becomes the
detection threshold ``k_j (a_j + b_j |dq_j| + c_j |ddq_j| + d_j (1 - tanh(|dq_j| / eps_j)))``
(d: what only a joint near rest shows, stiction), with ``k_j`` set for a stated false-alarm
rate, and its RMS the noise level of the force estimates and the camera-free localizer.
"""

from __future__ import annotations

import hashlib
import math
import warnings
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from vfsensor.detection import ContactDetector, Envelope
from vfsensor.errors import InputError, VfsensorWarning
from vfsensor.model import RobotModel
from vfsensor.observer import JointFriction, MomentumObserver

Array = NDArray[np.float64]
FORMAT = 1  # the CAL.toml layout's version
SMOOTHINGS = tuple(0.005 * 1.5**k for k in range(15))  # [rad/s] the Coulomb tanh velocities tried: 0.005-1.46
CUTOFF = 10.0  # [Hz] the fit's low-pass: the motion's band, well above an excitation's
FIT_RATE = 200.0  # [Hz] the fit's samples, at most (the signals are filtered well below)
HELD_OUT = 0.25  # the last quarter of the recording checks the fit
MIN_DURATION = 5.0  # [s] below this a recording cannot support a fit
SHORT = 30.0  # [s] below this: a warning, the prior decides much
MIN_TRAVEL = 0.05  # [rad] a joint that moves less cannot show its friction or inertia
SCALE_PRIOR = 0.05  # std of a motor-current robot's torque constants about the nominal ones
LINK_PRIOR = 0.2  # relative std of each link's inertial parameters about the URDF
FALSE_ALARMS = 1.0  # [1/h] the stated false-alarm rate of the thresholds
TOUCHED = 25.0  # a residual this many robust spreads out: a contact in the recording
MIN_THRESHOLD = 0.1  # [Nm] the least detection threshold of a joint
MIN_SIGMA = 4.0  # the thresholds' noise multiple never falls below this
MARGIN = 1.5  # ... nor below this times the largest seen in the recording
TORQUE_KINDS = ("sensor", "current")


@dataclass
class Calibration:
    """Corrections to a URDF model and the spread of the residual they leave.

    Attributes:
        robot: the model's name; urdf_sha256: the hash of its URDF text (with the payload
            and locks folded in), so a calibration is never applied to another robot.
        recording: the recording's file name (or a label) and ``recorded``: when it was fitted
            (ISO 8601, UTC).
        torque: "sensor" (joint torque sensors) or "current" (torque = current x constant).
        inertias: (n, 10) each link's inertial parameters after the fit, Pinocchio's order
            (m [kg], m c (3,) [kg m], I about the joint frame origin: Ixx, Ixy, Iyy, Ixz, Iyz,
            Izz [kg m^2]); the last link's include the payload.
        viscous, coulomb: (n,) friction [Nm s/rad], [Nm]; offset: (n,) torque offset [Nm].
        torque_scale: (n,) factor on the measured torque (1 for torque sensors).
        rotor_inertia: (n,) [kg m^2] added to the inertia matrix's diagonal (0 for sensors).
        gain: the observer gain K_I [1/s] the thresholds were measured with.
        envelope: (4, n) the residual's spread sigma_j = a_j + b_j |dq_j| + c_j |ddq_j|
            + d_j (1 - tanh(|dq_j| / smoothing_j)) ([Nm], [Nm s/rad], [Nm s^2/rad], [Nm]); ddq
            low-passed at the observer's pole; d: the spread that only a joint near rest shows
            (stiction, which a smooth friction model cannot know).
        sigma: (n,) the threshold's multiple of the spread per joint.
        residual_std: (n,) [Nm] RMS of the calibrated residual in free motion.
        rms_before, rms_after: (n,) [Nm] RMS residual on the held-out part, URDF model
            and calibrated.
        false_alarm_rate: [1/h] the rate the thresholds are set for (Gaussian tail).
        smoothing: (n,) [rad/s] the Coulomb term's tanh velocity per joint (fitted).
        notes: what the fit had to do (a link moved to the nearest physical body, say).
    """

    robot: str
    urdf_sha256: str
    recording: str
    recorded: str
    torque: str
    inertias: Array
    viscous: Array
    coulomb: Array
    offset: Array
    torque_scale: Array
    rotor_inertia: Array
    gain: float
    envelope: Array
    sigma: Array
    residual_std: Array
    rms_before: Array
    rms_after: Array
    false_alarm_rate: float = FALSE_ALARMS
    smoothing: Array = field(default_factory=lambda: np.array([0.01]))
    notes: list[str] = field(default_factory=list)

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.viscous)

    # -- use ------------------------------------------------------------------------------
    def check(self, robot: RobotModel) -> None:
        """Refuse (InputError) to apply this calibration to another robot or URDF."""
        if robot.n != self.n:
            raise InputError(f"the calibration is for {self.n} joints ({self.robot}), the robot {robot.name} has "
                             f"{robot.n}")
        digest = urdf_hash(robot)
        if digest != self.urdf_sha256:
            raise InputError(f"the calibration was made for robot {self.robot!r} with another URDF (or payload) "
                             f"(sha256 {self.urdf_sha256[:12]}..., this one {digest[:12]}...): calibrate this robot")

    def model(self, robot: RobotModel) -> RobotModel:
        """A copy of ``robot`` with the calibrated inertial parameters and rotor inertia."""
        self.check(robot)
        out = robot.with_inertias([pin.Inertia.FromDynamicParameters(p) for p in self.inertias])
        out.pin.armature = np.asarray(self.rotor_inertia, dtype=float).copy()  # (the model's: data need not change)
        return out

    def friction(self) -> JointFriction:
        """The fitted joint friction and offset, as the observer subtracts them."""
        return JointFriction(self.viscous, self.coulomb, self.smoothing, offset=self.offset)

    def envelope_thresholds(self) -> Envelope:
        """The detection thresholds as a detector's Envelope."""
        a, b, c, d = self.sigma * self.envelope
        return Envelope(a, b, c, d, self.smoothing, self.gain)

    def detector(self, **options: Any) -> ContactDetector:
        """A per-joint ContactDetector whose thresholds follow the motion (``options``: its
        other arguments)."""
        env = self.envelope_thresholds()
        return ContactDetector(self.n, threshold=env.at_rest(), mode="joint", envelope=env, **options)

    def thresholds(self, dq: Array, ddq: Array) -> Array:
        """(n,) detection thresholds [Nm] at joint speeds dq [rad/s] and accelerations ddq
        [rad/s^2] (ddq low-passed as ``envelope`` says), for (n,) or (N, n) arrays."""
        noise, stiction = self.envelope_thresholds().parts(np.asarray(dq), np.asarray(ddq))
        return noise + stiction

    # -- files ----------------------------------------------------------------------------
    def save(self, path: str | Path) -> Path:
        """Write CAL.toml (atomically): every value with its unit in the comment above it."""
        from vfsensor.io.toml import write_toml

        def arr(x: Any) -> Any:
            return np.asarray(x, dtype=float).tolist()

        header = (f"vfsensor calibration of {self.robot} from {self.recording} ({self.recorded}).\n"
                  "Units: inertias per link [m kg, m*c kg m, Ixx Ixy Iyy Ixz Iyz Izz kg m^2 about the joint frame];\n"
                  "viscous Nm s/rad; coulomb, offset Nm; rotor_inertia kg m^2; gain 1/s; envelope rows a [Nm],\n"
                  "b [Nm s/rad], c [Nm s^2/rad], d [Nm]; residual_std, rms_* Nm; false_alarm_rate 1/h.\n"
                  + "".join(f"{note}\n" for note in self.notes))
        return write_toml(path, {
            "calibration": {"format": FORMAT, "robot": self.robot, "urdf_sha256": self.urdf_sha256,
                            "recording": self.recording, "recorded": self.recorded, "torque": self.torque},
            "model": {"inertias": arr(self.inertias), "rotor_inertia": arr(self.rotor_inertia)},
            "drives": {"viscous": arr(self.viscous), "coulomb": arr(self.coulomb), "smoothing": arr(self.smoothing),
                       "offset": arr(self.offset), "torque_scale": arr(self.torque_scale)},
            "thresholds": {"gain": self.gain, "envelope": arr(self.envelope), "sigma": arr(self.sigma),
                           "false_alarm_rate": self.false_alarm_rate, "residual_std": arr(self.residual_std)},
            "held_out": {"rms_before": arr(self.rms_before), "rms_after": arr(self.rms_after)},
        }, header)

    @classmethod
    def load(cls, path: str | Path) -> Calibration:
        """Read a CAL.toml written by ``save``; InputError naming the file and key when malformed."""
        from vfsensor.io.toml import read_toml

        data = read_toml(path, "calibration")

        def get(table: str, key: str) -> Any:
            try:
                return data[table][key]
            except (KeyError, TypeError):
                raise InputError(f"{path}: not a vfsensor calibration (no {table}.{key})") from None

        if get("calibration", "format") != FORMAT:
            raise InputError(f"{path}: calibration format {get('calibration', 'format')!r}, this vfsensor reads "
                             f"{FORMAT}")
        n = len(get("drives", "viscous"))

        def array(table: str, key: str, shape: tuple[int, ...]) -> Array:
            try:
                value = np.asarray(get(table, key), dtype=float)
            except (TypeError, ValueError):
                raise InputError(f"{path}: {table}.{key} must be numbers") from None
            if value.shape != shape or not np.isfinite(value).all():
                raise InputError(f"{path}: {table}.{key} must be {shape} finite numbers, got shape {value.shape}")
            return value

        cal = cls(str(get("calibration", "robot")), str(get("calibration", "urdf_sha256")),
                  str(get("calibration", "recording")), str(get("calibration", "recorded")),
                  str(get("calibration", "torque")), array("model", "inertias", (n, 10)),
                  array("drives", "viscous", (n,)), array("drives", "coulomb", (n,)), array("drives", "offset", (n,)),
                  array("drives", "torque_scale", (n,)), array("model", "rotor_inertia", (n,)),
                  float(array("thresholds", "gain", ())), array("thresholds", "envelope", (4, n)),
                  array("thresholds", "sigma", (n,)), array("thresholds", "residual_std", (n,)),
                  array("held_out", "rms_before", (n,)), array("held_out", "rms_after", (n,)),
                  float(array("thresholds", "false_alarm_rate", ())), array("drives", "smoothing", (n,)))
        if (cal.viscous < 0).any() or (cal.coulomb < 0).any() or (cal.rotor_inertia < 0).any() \
                or (cal.envelope < 0).any() or (cal.sigma <= 0).any() or (cal.torque_scale <= 0).any() \
                or (cal.smoothing <= 0).any():
            raise InputError(f"{path}: friction, rotor inertia and thresholds must be >= 0, torque scales and "
                             "smoothing > 0")
        for i, p in enumerate(cal.inertias):
            if not consistent(p):
                raise InputError(f"{path}: link {i + 1}'s inertial parameters are not physically consistent")
        return cal


def urdf_hash(robot: RobotModel) -> str:
    """sha256 of what the calibration depends on: the URDF text, the payload, the locks."""
    h = hashlib.sha256(Path(robot.urdf_path).read_bytes())
    h.update(repr((robot.payload, sorted(robot.locked.items()))).encode())
    return h.hexdigest()


def consistent(params: Array, tol: float = 1e-12) -> bool:
    """Whether 10 inertial parameters (Pinocchio's order) are a physical body: mass > 0 and the
    4x4 pseudo-inertia [[S, h], [h^T, m]] positive semi-definite (S = tr(I)/2 1 - I)."""
    if not params[0] > 0:
        return False
    J = _pseudo_inertia(params)
    return bool(np.linalg.eigvalsh(J).min() >= -tol * max(1.0, float(np.abs(J).max())))


def _pseudo_inertia(p: Array) -> Array:
    """The 4x4 pseudo-inertia [[S, h], [h^T, m]] of 10 inertial parameters (S = tr(I)/2 1 - I)."""
    I = np.array([[p[4], p[5], p[7]], [p[5], p[6], p[8]], [p[7], p[8], p[9]]])
    J = np.empty((4, 4))
    J[:3, :3] = 0.5 * np.trace(I) * np.eye(3) - I
    J[:3, 3] = J[3, :3] = p[1:4]
    J[3, 3] = p[0]
    return J


# -- the fit --------------------------------------------------------------------------------
def calibrate(robot: str | RobotModel, t: Any, q: Any, dq: Any, tau: Any, *, torque: str = "sensor",
              links: bool = True, gain: float = 50.0, recording: str = "", false_alarm_rate: float = FALSE_ALARMS,
              progress: bool = False) -> Calibration:
    """Fit a Calibration from a recording of free motion (nothing touching the robot).

    Args:
        robot: the URDF model (name, path or RobotModel, with its ``payload`` if given).
        t: (N,) [s] strictly increasing; q: (N, n) [rad]; dq: (N, n) [rad/s] or None (derived
            from q); tau: (N, n) measured joint torques [Nm].
        torque: "sensor" (link-side torque sensors) or "current" (torque = current x a
            nominal constant): the latter fits a torque scale and rotor inertia per joint too.
        links: fit corrections of every link's inertial parameters (False: the last link's
            only, the payload).
        gain: the observer gain K_I [1/s] the thresholds are measured with (use the same).
        recording: a name for the recording (its file name), written into the calibration.
        false_alarm_rate: [1/h] the false contacts per hour the thresholds allow.

    Raises:
        InputError: a recording that cannot support the fit (too short, a joint that never
            moves, inconsistent shapes, NaNs); a warning for a short one or a contact in it.
    """
    from vfsensor.progress import bar

    model = RobotModel.load(robot)
    n = model.n
    if torque not in TORQUE_KINDS:
        raise InputError(f"torque must be one of {', '.join(TORQUE_KINDS)}, got {torque!r}")
    t, q, tau = _rows(t, "t", None), _rows(q, "q", n), _rows(tau, "tau", n)
    if not len(t) == len(q) == len(tau):
        raise InputError(f"t, q and tau must have one row per sample, got {len(t)}, {len(q)}, {len(tau)}")
    if len(t) < 3 or not (np.diff(t) > 0).all():
        raise InputError("calibration needs 3 or more samples with strictly increasing time stamps")
    fs = 1.0 / float(np.median(np.diff(t)))
    dq = np.gradient(q, t, axis=0) if dq is None else _rows(dq, "dq", n)
    if len(dq) != len(t):
        raise InputError(f"dq must have one row per sample, got {len(dq)} for {len(t)}")
    _check_recording(model, t, q)
    gain = float(gain)
    current = torque == "current"

    # zero-phase low-pass of velocity and torque (the same filter on both sides of the
    # balance), acceleration from the filtered velocity
    dq_f, tau_f = _lowpass(dq, fs), _lowpass(tau, fs)
    ddq_f = np.gradient(dq_f, t, axis=0)
    edge = int(round(0.5 * fs))  # the filter's edges are not trusted
    use = np.arange(edge, len(t) - edge, max(1, int(round(fs / FIT_RATE))))
    split = t[0] + (1.0 - HELD_OUT) * (t[-1] - t[0])
    train = use[t[use] < split]

    nominal = np.array([p.toDynamicParameters() for p in list(model.pin.inertias)[1:]])  # (n, 10)
    rows, rhs, urdf = [], [], []
    for k in bar(train.tolist(), "regressor", progress):
        Y = pin.computeJointTorqueRegressor(model.pin, model.data, q[k], dq_f[k], ddq_f[k])
        rows.append(Y)
        urdf.append(Y @ nominal.ravel())  # the URDF's inverse dynamics
        rhs.append(tau_f[k] - urdf[-1])
    model._kinematics_of = None
    Ys = np.array(rows)  # (T, n, 10 n)
    b = np.array(rhs)  # (T, n)
    blocks, names = _design(Ys, dq_f[train], ddq_f[train], np.array(urdf), n, links, current)
    A = np.concatenate(blocks, axis=2)  # (T, n, p)
    prior, lower, upper = _prior(model, nominal, names, links)

    # weighted, regularized least squares: rows per joint weighted by the misfit's spread,
    # re-estimated from each fit (joints differ by orders of magnitude in torque); a torque
    # scale s multiplies the links' corrections too (s Y dpi): their rows scaled by the last s
    cols = np.array([i for kind, i in names if kind == "link"], dtype=np.intp)
    scales = [p for p, (kind, _) in enumerate(names) if kind == "scale"]
    # The fit's samples are not independent (the signals are filtered to CUTOFF): the data
    # count as span * 2 * CUTOFF samples, so that the prior keeps its say where the motion
    # tells little (a scale against the masses, say).
    share = math.sqrt(min(1.0, (t[train[-1]] - t[train[0]]) * 2.0 * CUTOFF / len(train)))
    w = share / np.maximum(b.std(axis=0), 1e-3)
    smoothing = _fit_smoothing(A, b, w, prior, lower, upper, names, dq, fs, train)
    x = np.zeros(A.shape[2])
    for _ in range(3):
        R, c = _compress(A, b, w, prior)
        x = _bounded(R, c, lower / prior, upper / prior) * prior
        misfit = b - np.einsum("tjp,p->tj", A, x)
        w = share / np.maximum(np.sqrt((misfit**2).mean(axis=0)), 1e-3)
    fixed = np.zeros(A.shape[2], dtype=bool)
    if scales:  # the links' rows times the scale found, the scale held: the fit exact, not to first order
        A[:, :, : len(cols)] *= (1.0 + x[scales])[None, :, None]
        fixed[scales] = True
        x = _fit_holding(A, b, w, prior, lower, upper, x, fixed)
    x, inertias, held = _physical_links(A, b, w, prior, lower, upper, x, fixed, nominal, n - len(cols) // 10)
    notes = [f"link {i + 1}: the fit was no physical body; moved to the nearest one" for i in held]
    drives = _drives(x, names, n)
    s = 1.0 + drives["scale"]  # measured / true torque
    cal = Calibration(model.name, urdf_hash(model), recording, datetime.now(timezone.utc).isoformat(timespec="seconds"),
                      torque, inertias, drives["viscous"] / s, drives["coulomb"] / s, drives["offset"] / s,
                      1.0 / s, drives["rotor"] / s, gain, np.zeros((3, n)), np.ones(n), np.zeros(n),
                      np.zeros(n), np.zeros(n), float(false_alarm_rate), smoothing, notes)
    _spread(cal, model, t, q, dq, tau, split, progress)
    return cal


def _rows(value: Any, name: str, n: int | None) -> Array:
    from vfsensor._checks import real_array

    arr = real_array(value, name, show=lambda v: type(v).__name__)
    want = 1 if n is None else 2
    if arr.ndim != want or (n is not None and arr.shape[1] != n):
        raise InputError(f"{name} must have shape {'(N,)' if n is None else f'(N, {n})'}, got {arr.shape}")
    if not np.isfinite(arr).all():
        raise InputError(f"{name} contains NaN or infinite values: a calibration needs a clean recording")
    return arr


def _check_recording(model: RobotModel, t: Array, q: Array) -> None:
    span = float(t[-1] - t[0])
    if span < MIN_DURATION:
        raise InputError(f"the recording lasts {span:.1f} s: a calibration needs {MIN_DURATION:g} s or more of "
                         "free motion (a minute is best)")
    if span < SHORT:
        warnings.warn(f"the recording lasts {span:.1f} s: under {SHORT:g} s the fit leans on the URDF "
                      "(a minute of free motion is best)", VfsensorWarning, stacklevel=3)
    travel = q.max(axis=0) - q.min(axis=0)
    still = [model.joint_names[j] for j in range(model.n) if travel[j] < MIN_TRAVEL]
    if still:
        raise InputError(f"joint(s) {', '.join(still)} move less than {MIN_TRAVEL} rad in the recording: their "
                         "friction and inertia cannot be seen; record a motion that moves every joint")


def _lowpass(x: Array, fs: float) -> Array:
    from scipy.signal import butter, sosfiltfilt

    cutoff = min(CUTOFF, 0.2 * fs)
    return sosfiltfilt(butter(4, cutoff, fs=fs, output="sos"), x, axis=0)


def _design(Y: Array, dq: Array, ddq: Array, urdf: Array, n: int, links: bool,
            current: bool) -> tuple[list[Array], list[tuple[str, int]]]:
    """The regression's column blocks (T, n, p_i) and each column's (kind, index); the Coulomb
    block is left zero (its feature depends on the smoothing, chosen by the fit).

    A motor-current robot measures s_j times the torque: tau_m = s (tau_URDF + Y dpi + ...),
    fitted first as tau_m - tau_URDF = ds tau_URDF + Y dpi + ..., then with s held and the
    links' rows times s (exact), the friction, offset and rotor inertia in measured units
    (divided by s afterwards).
    The scale multiplies the model's torque, not the noisy measured one: a fit of k tau_m
    would shrink k to shrink the noise."""
    T = len(Y)
    first = 0 if links else n - 1
    blocks = [Y[:, :, 10 * first:]]
    names = [("link", i) for i in range(10 * first, 10 * n)]

    per_joint = [("viscous", dq), ("coulomb", np.zeros((T, n))), ("offset", np.ones((T, n)))]
    if current:  # k tau_m = ... : the scale's correction dk enters as -dk tau_m
        per_joint += [("rotor", ddq), ("scale", urdf)]
    for kind, values in per_joint:
        blocks.append(_diagonal(values))
        names += [(kind, j) for j in range(n)]
    return blocks, names


def _fit_smoothing(A: Array, b: Array, w: Array, prior: Array, lower: Array, upper: Array,
                   names: list[tuple[str, int]], dq: Array, fs: float, train: NDArray[np.intp]) -> Array:
    """Each joint's Coulomb smoothing [rad/s] (how sharp its reversal is), its Coulomb columns
    of A set to it. The Coulomb term is a step at a reversal: its feature is the step filtered
    as the torque is (the step of the filtered velocity would be sharper than the filtered
    torque's). Of the grid SMOOTHINGS, the one that fits each joint's rows best (its column
    touches that joint's rows alone), then refined between that one's neighbours."""
    cols = [p for p, (kind, _) in enumerate(names) if kind == "coulomb"]
    fits = []
    for eps in SMOOTHINGS:
        A[:, :, cols] = _diagonal(_lowpass(np.tanh(dq / eps), fs)[train])
        R, c = _compress(A, b, w, prior)
        x = _bounded(R, c, lower / prior, upper / prior) * prior
        fits.append(np.sqrt(((b - np.einsum("tjp,p->tj", A, x)) ** 2).mean(axis=0)))
    smoothing = np.array(SMOOTHINGS)[np.argmin(np.array(fits), axis=0)]
    A[:, :, cols] = _diagonal(_lowpass(np.tanh(dq / smoothing), fs)[train])
    R, c = _compress(A, b, w, prior)
    x = _bounded(R, c, lower / prior, upper / prior) * prior
    smoothing = _refine_smoothing(A, b, x, names, smoothing, dq, fs, train)
    A[:, :, cols] = _diagonal(_lowpass(np.tanh(dq / smoothing), fs)[train])
    return smoothing


def _physical_links(A: Array, b: Array, w: Array, prior: Array, lower: Array, upper: Array, x: Array,
                    fixed: NDArray[np.bool_], nominal: Array, first: int) -> tuple[Array, Array, list[int]]:
    """Every fitted link (``first``..n-1, 0-based) a physical body: one whose fit is not is
    moved to the nearest one (its pseudo-inertia's negative eigenvalues raised to zero: such a
    fit strays in directions the motion hardly excites) and held there while the rest is
    fitted again. The unknowns, the (n, 10) links' parameters, and the links moved."""
    n = len(nominal)
    held: dict[int, Array] = {}
    for _ in range(n + 1):
        inertias = nominal.copy()
        inertias[first:] += x[: 10 * (n - first)].reshape(-1, 10)
        odd = [i for i in range(first, n) if i not in held and not consistent(inertias[i])]
        if not odd:
            break
        for i in odd:
            held[i] = _nearest_body(inertias[i])
            part = slice(10 * (i - first), 10 * (i - first) + 10)
            x[part], fixed[part] = held[i] - nominal[i], True
        x = _fit_holding(A, b, w, prior, lower, upper, x, fixed)
    for i, params in held.items():
        inertias[i] = params
    return x, inertias, sorted(held)


def _refine_smoothing(A: Array, b: Array, x: Array, names: list[tuple[str, int]], smoothing: Array, dq: Array,
                      fs: float, train: NDArray[np.intp]) -> Array:
    """Each joint's Coulomb smoothing refined between the grid's neighbours of its best: the
    joint's own friction and offset refitted (the rest of the fit held) for each candidate."""
    from scipy.optimize import lsq_linear

    out = smoothing.copy()
    for j in range(len(smoothing)):
        own = [p for p, (kind, i) in enumerate(names) if i == j and kind in ("viscous", "coulomb", "offset")]
        target = b[:, j] - A[:, j, :] @ x + A[:, j, own] @ x[own]  # what the joint's friction must explain
        viscous = A[:, j, own[0]]
        best = np.inf
        for eps in smoothing[j] * np.geomspace(1 / 1.5, 1.5, 11):
            X = np.column_stack([viscous, _lowpass(np.tanh(dq[:, j] / eps), fs)[train], np.ones(len(train))])
            fit = lsq_linear(X, target, bounds=([0.0, 0.0, -np.inf], [np.inf, np.inf, np.inf]))
            if fit.cost < best:
                best, out[j] = fit.cost, eps
    return out


def _diagonal(values: Array) -> Array:
    """(T, n, n) per-joint columns: ``values`` (T, n) on each sample's diagonal."""
    T, n = values.shape
    out = np.zeros((T, n, n))
    out[:, np.arange(n), np.arange(n)] = values
    return out


def _prior(model: RobotModel, nominal: Array, names: list[tuple[str, int]],
           links: bool) -> tuple[Array, Array, Array]:
    """Per column: the prior's std (the regularization toward the URDF) and the bounds."""
    n = model.n
    size = np.where(model.effort_limit > 0, model.effort_limit, 100.0)  # [Nm] the drive's size
    reach = max(0.1, float(np.linalg.norm(model.link_placements(np.zeros(n))[1][-1])))  # [m]
    std, lower, upper = [], [], []
    last = n - 1
    for kind, i in names:
        lo, hi = -np.inf, np.inf
        if kind == "link":
            link, k = divmod(i, 10)
            m = nominal[link, 0]
            if link == last:  # the payload: anything the size of the robot's last links
                scale_m = max(1.0, m)
                s = [scale_m, scale_m * 0.1, scale_m * 0.1, scale_m * 0.1] + [scale_m * 0.01] * 6
                lo = -m if k == 0 else -np.inf  # the mass cannot go below zero
            else:
                extent = 0.05 * reach  # [m] a link's size, for its first moments and inertias
                s = [m, m * extent, m * extent, m * extent] + [m * extent**2] * 6
                s = [LINK_PRIOR * v for v in s]
                s = [max(v, abs(nominal[link, j]) * LINK_PRIOR) for j, v in enumerate(s)]
            std.append(s[k])
        elif kind in ("viscous", "coulomb"):
            std.append(0.1 * size[i])
            lo = 0.0
        elif kind == "offset":
            std.append(0.05 * size[i])
        elif kind == "rotor":
            std.append(0.01 * size[i])
            lo = 0.0
        else:  # scale: measured / true torque - 1
            std.append(SCALE_PRIOR)
            lo, hi = -0.5, 1.0
        lower.append(lo)
        upper.append(hi)
    return np.array(std), np.array(lower), np.array(upper)


def _compress(A: Array, b: Array, w: Array, prior: Array) -> tuple[Array, Array]:
    """The fit sum_t |W (A_t x - b_t)|^2 + |x / prior|^2 in the unknowns z = x / prior, reduced
    to the equivalent |R z - c|^2 of p rows (R (p, p) upper triangular, c (p,)), by the
    Cholesky factor of its normal equations (the prior keeps them well conditioned)."""
    p = A.shape[2]
    Aw = (A * w[None, :, None]).reshape(-1, p) * prior[None, :]
    R = np.asarray(np.linalg.cholesky(Aw.T @ Aw + np.eye(p)).T, dtype=float)
    c = np.asarray(np.linalg.solve(R.T, Aw.T @ (b * w[None, :]).ravel()), dtype=float)
    return R, c


def _bounded(R: Array, c: Array, lower: Array, upper: Array) -> Array:
    """argmin |R z - c| within the bounds."""
    from scipy.optimize import lsq_linear

    return np.asarray(lsq_linear(R, c, bounds=(lower, upper), method="bvls").x)


def _fit_holding(A: Array, b: Array, w: Array, prior: Array, lower: Array, upper: Array, x: Array,
                 fixed: NDArray[np.bool_]) -> Array:
    """The fit's unknowns with those marked ``fixed`` held at their values in ``x``."""
    out = x.copy()
    free = ~fixed
    R, c = _compress(A[:, :, free], b - A[:, :, fixed] @ x[fixed], w, prior[free])
    out[free] = _bounded(R, c, lower[free] / prior[free], upper[free] / prior[free]) * prior[free]
    return out


def _nearest_body(p: Array) -> Array:
    """The physically consistent parameters nearest to ``p`` (10, Pinocchio's order): its
    pseudo-inertia with the negative eigenvalues raised to a small floor."""
    values, vectors = np.linalg.eigh(_pseudo_inertia(p))
    J = (vectors * np.maximum(values, 1e-9 * max(float(values.max()), 1e-9))) @ vectors.T
    S = J[:3, :3]  # I = tr(S) 1 - S
    I = np.trace(S) * np.eye(3) - S
    return np.array([J[3, 3], *J[:3, 3], I[0, 0], I[0, 1], I[1, 1], I[0, 2], I[1, 2], I[2, 2]])


def _drives(x: Array, names: list[tuple[str, int]], n: int) -> dict[str, Array]:
    out = {kind: np.zeros(n) for kind in ("viscous", "coulomb", "offset", "rotor", "scale")}
    for value, (kind, i) in zip(x.tolist(), names):
        if kind != "link":
            out[kind][i] = value
    return out


def residuals(robot: RobotModel, t: Array, q: Array, dq: Array, tau: Array, gain: float,
              calibration: Calibration | None = None, progress: bool = False) -> Array:
    """The observer's residual (N, n) [Nm] over a recording, with the URDF model or calibrated."""
    from vfsensor.progress import bar

    if calibration is None:
        observer = MomentumObserver(robot, gain)
    else:
        observer = MomentumObserver(calibration.model(robot), gain, calibration.friction(),
                                    torque_scale=calibration.torque_scale)
    block = 2048  # samples at once (inputs checked by the caller): the observer's offline fast path
    out = [observer.step_many(t[i: i + block], q[i: i + block], tau[i: i + block], dq[i: i + block])[0]
           for i in bar(range(0, len(t), block), "residual", progress)]
    return np.concatenate(out)


def filtered_acceleration(t: Array, dq: Array, gain: float) -> Array:
    """(N, n) joint accelerations [rad/s^2]: the backward difference of dq low-passed at the
    observer's pole exp(-K_I dt), as the live detector computes them (the residual's model
    error follows the acceleration through the same filter)."""
    out = np.zeros_like(dq)
    for k in range(1, len(t)):
        dt = t[k] - t[k - 1]
        a = math.exp(-gain * dt)
        out[k] = a * out[k - 1] + (1.0 - a) * (dq[k] - dq[k - 1]) / dt
    return out


def _spread(cal: Calibration, model: RobotModel, t: Array, q: Array, dq: Array, tau: Array, split: float,
            progress: bool) -> None:
    """The calibrated residual's spread over the recording: the thresholds, the noise level,
    and the held-out RMS before and after."""
    from scipy.optimize import nnls
    from scipy.stats import norm

    before = residuals(model, t, q, dq, tau, cal.gain, None, progress)
    after = residuals(model, t, q, dq, tau, cal.gain, cal, progress)
    settled = t >= t[0] + 5.0 / cal.gain  # the observer's start-up transient is no model error
    held = settled & (t >= split)
    cal.rms_before = np.sqrt((before[held] ** 2).mean(axis=0))
    cal.rms_after = np.sqrt((after[held] ** 2).mean(axis=0))
    r = after[settled]
    speed = np.abs(dq[settled])
    accel = np.abs(filtered_acceleration(t, dq, cal.gain)[settled])
    rest = 1.0 - np.tanh(speed / cal.smoothing)
    env = np.zeros((4, cal.n))
    for j in range(cal.n):  # mean |r| = sqrt(2/pi) sigma for a Gaussian: fit the mean, report sigma
        X = np.column_stack([np.ones(len(r)), speed[:, j], accel[:, j], rest[:, j]])
        coef, _ = nnls(X, np.abs(r[:, j]))
        env[:, j] = coef * math.sqrt(math.pi / 2)
        env[0, j] = max(env[0, j], 1e-3)
    cal.envelope = env
    # a false-alarm rate per hour over the joints' independent samples (the residual is a
    # first-order filter at K_I: about K_I / 2 independent samples a second)
    p = cal.false_alarm_rate / 3600.0 / (cal.gain / 2.0) / cal.n
    gaussian = float(norm.isf(p / 2.0))
    cal.sigma = np.ones(cal.n)
    seen = np.abs(r) / (cal.thresholds(dq[settled], accel) + 1e-12)  # with sigma = 1
    cal.sigma = np.maximum(max(MIN_SIGMA, gaussian), MARGIN * seen.max(axis=0))
    # no threshold under MIN_THRESHOLD: a quiet distal joint's spread is a few mNm, which a
    # motion faster than the recording's exceeds with no contact at all
    cal.envelope[0] = np.maximum(cal.envelope[0], MIN_THRESHOLD / cal.sigma)
    cal.residual_std = np.sqrt((r**2).mean(axis=0))
    # a contact shows as a residual far beyond its robust spread (1.48 MAD: what the bulk of
    # the samples, untouched, spread by)
    robust = 1.4826 * np.median(np.abs(r - np.median(r, axis=0)), axis=0)
    over = np.abs(r).max(axis=0) / np.maximum(robust, 1e-6)
    if (over > TOUCHED).any():
        j = int(np.argmax(over))
        k = int(np.argmax(np.abs(r[:, j])))
        warnings.warn(f"joint {j + 1}'s residual reaches {over[j]:.0f} times its spread at t = "
                      f"{t[settled][k] - t[0]:.2f} s of the recording: was something touching the robot? "
                      "(a calibration needs free motion)", VfsensorWarning, stacklevel=3)
