"""The MuJoCo world: the robot from its URDF, a scene, things that push on it, and sensors.

The world produces only what a real robot's sensors give (t, q, dq, applied tau, with
optional quantization and noise) and keeps the ground truth (true external joint torque,
contact forces and points) beside it, for scoring only.

Things that act on the robot are *agents*: each adds its bodies to the MuJoCo spec before
compilation, binds to the compiled model, acts at every physics step and reports its
ground truth at every sample. PointForce and HangingMass live here; hands in
``vfsensor.sim.hands``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import mujoco
import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from vfsensor._checks import scalar, vector
from vfsensor.errors import InputError, ModelError
from vfsensor.model import RobotModel
from vfsensor.progress import bar
from vfsensor.robots import BUNDLED
from vfsensor.sim.imperfect import Imperfections

Array = NDArray[np.float64]
# Geoms collide by these bits: robot links touch pushing bodies, never each other or the floor.
ROBOT_CONTYPE, ROBOT_CONAFFINITY = 1, 0
PUSHER_CONTYPE, PUSHER_CONAFFINITY = 0, 1
KINECT_POSITION = (2.8, 0.0, 1.6)  # [m] the paper's Kinect: 2.8 m behind the robot, 1.6 m up
KINECT_TARGET = (-0.3, 0.0, 0.45)


class Agent(Protocol):
    """Something in the world that acts on the robot."""

    def build(self, spec: mujoco.MjSpec, world: World) -> None:
        """Add bodies, geoms and equalities to the spec before it compiles."""

    def bind(self, world: World) -> None:
        """Look up ids in the compiled model; called after every reset, robot placed."""

    def apply(self, world: World) -> None:
        """Act before each physics step (the world zeroed qfrc_applied just before)."""

    def truth(self, world: World) -> dict[str, float]:
        """Ground-truth values at the current sample, e.g. {"f1_x": ...}."""


@dataclass(frozen=True)
class SensorNoise:
    """What a real arm's sensors add to the signals.

    Attributes:
        encoder_resolution: joint position quantum [rad] (0: ideal encoders).
        velocity_std: white noise on the measured joint velocity [rad/s].
        torque_std: white noise on the measured applied torque [Nm].
        seed: random seed.
    """

    encoder_resolution: float = 0.0
    velocity_std: float = 0.0
    torque_std: float = 0.0
    seed: int = 0

    @classmethod
    def realistic(cls, seed: int = 0) -> SensorNoise:
        """Figures of a torque-controlled lightweight arm: 20-bit encoders, 0.02 Nm noise."""
        return cls(encoder_resolution=2 * np.pi / 2**20, velocity_std=1e-3, torque_std=0.02, seed=seed)


def kinect_pose(robot: RobotModel) -> tuple[Array, Array]:
    """Position and target [m] of a Kinect-like camera for ``robot``: the paper's pose for
    the LWR (2.8 m behind, 1.6 m up), scaled by the arm's reach for any other arm."""
    _, p = robot.link_placements(np.clip(np.zeros(robot.n), robot.lower, robot.upper))
    reach = float(np.max(np.linalg.norm(p - p[0], axis=1))) + max((s.size[0] for s in robot.shapes
                                                                   if s.link == robot.n), default=0.0)
    scale = 1.0 if robot.name in BUNDLED else float(np.clip(reach / 1.18, 0.8, 1.6))
    return np.array(KINECT_POSITION) * scale, np.array(KINECT_TARGET) * scale


def look_at(position: Sequence[float] | Array, target: Sequence[float] | Array) -> Array:
    """MuJoCo camera ``xyaxes`` (6,) for a camera at ``position`` looking at ``target``."""
    forward = np.asarray(target, float) - np.asarray(position, float)
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    return np.concatenate([right, np.cross(right, forward)])


class World:
    """The robot in a MuJoCo scene, sampled like a real controller at ``dt``.

    Args:
        robot: bundled name, URDF path or RobotModel: the true robot.
        agents: things that act on the robot (PointForce, HangingMass, Hand, ...).
        dt: sample period of the joint signals [s].
        substeps: physics steps per sample (RK4 integration).
        noise: sensor imperfections of the recorded signals.
        imperfect: how the true robot differs from ``robot``'s URDF (friction, rotor inertia,
            inertial errors, an unmodelled tool, torque offsets and scale); None: exactly it.
    """

    def __init__(self, robot: str | RobotModel = "lwr4", agents: Sequence[Agent] = (),
                 dt: float = 1e-3, substeps: int = 4, noise: SensorNoise | None = None,
                 imperfect: Imperfections | None = None) -> None:
        self.robot = RobotModel.load(robot)
        self.n = self.robot.n
        if not dt > 0 or substeps < 1:
            raise InputError(f"dt must be > 0 and substeps >= 1, got dt={dt}, substeps={substeps}")
        self.dt, self.substeps = float(dt), int(substeps)
        self.agents = list(agents)
        self.noise = noise or SensorNoise()
        try:
            spec = mujoco.MjSpec.from_string(self.robot.mujoco_urdf())
        except ValueError as exc:
            raise ModelError(f"MuJoCo cannot load {self.robot.urdf_path}: {exc}") from exc
        for mesh in spec.meshes:  # URDF meshes are often open or inconsistently wound
            mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL
        self._scene(spec)
        self.imperfect = imperfect
        if imperfect is not None:
            imperfect.build(spec, self.robot)
        for agent in self.agents:
            agent.build(spec, self)
        self.spec = spec
        self.model = spec.compile()
        self.model.opt.timestep = self.dt / self.substeps
        self.model.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
        self.data = mujoco.MjData(self.model)
        self.link_body = [0] + [self.model.body(name).id for name in self.robot.link_names[1:]]
        self.reset(np.zeros(self.n))

    def _scene(self, spec: mujoco.MjSpec) -> None:
        spec.compiler.discardvisual = False  # keep non-colliding scene geoms (the URDF's visuals are gone)
        for geom in spec.geoms:  # the robot's own collision shapes
            geom.contype, geom.conaffinity = ROBOT_CONTYPE, ROBOT_CONAFFINITY
        for i in range(self.n):
            spec.add_actuator(name=f"motor{i + 1}", target=self.robot.joint_names[i],
                              trntype=mujoco.mjtTrn.mjTRN_JOINT, ctrllimited=mujoco.mjtLimited.mjLIMITED_TRUE,
                              ctrlrange=[-self.robot.effort_limit[i], self.robot.effort_limit[i]])
        world = spec.worldbody
        world.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[3, 3, 0.05],
                       rgba=[0.45, 0.45, 0.5, 1], contype=0, conaffinity=0)
        world.add_light(pos=[0.5, 0.5, 3.0], dir=[0, 0, -1])
        position, target = kinect_pose(self.robot)
        world.add_camera(name="kinect", pos=list(position), fovy=45.6, quat=camera_quat(look_at(position, target)))

    # -- state -------------------------------------------------------------------------
    @property
    def t(self) -> float:
        """Simulation time [s]."""
        return float(self.data.time)

    @property
    def q(self) -> Array:
        """True joint positions [rad], (n,)."""
        return np.array(self.data.qpos[: self.n])

    @property
    def dq(self) -> Array:
        """True joint velocities [rad/s], (n,)."""
        return np.array(self.data.qvel[: self.n])

    def reset(self, q0: Any, dq0: Any = None) -> None:
        """Put the robot at q0 [rad] moving at dq0 [rad/s] (default rest), time 0."""
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[: self.n] = self.robot.check_q(q0, "q0")
        self.data.qvel[: self.n] = np.zeros(self.n) if dq0 is None else self.robot.check_q(dq0, "dq0")
        self._rng = np.random.default_rng(self.noise.seed)
        mujoco.mj_forward(self.model, self.data)
        for agent in self.agents:
            agent.bind(self)
        mujoco.mj_forward(self.model, self.data)
        self.tau = np.zeros(self.n)
        self._tau_ext = np.zeros(self.n)

    def link_pose(self, link: int) -> tuple[Array, Array]:
        """True rotation (3, 3) and origin (3,) of link i (0 = base) in the base frame."""
        body = self.link_body[link]
        return np.array(self.data.xmat[body]).reshape(3, 3), np.array(self.data.xpos[body])

    def bias(self) -> Array:
        """The robot's own C(q, dq) dq + g(q) [Nm], as its internal controller knows it."""
        return np.array(self.data.qfrc_bias[: self.n])

    def mass_matrix(self) -> Array:
        """The robot's M(q) [kg m^2], (n, n), at the current state."""
        full = np.zeros((self.model.nv, self.model.nv))
        mujoco.mj_fullM(self.model, self.data, full)
        return full[: self.n, : self.n]

    def external_torque(self) -> Array:
        """Ground truth: the mean joint torque [Nm] (n,) of everything but the drives and joint
        limits over the last sample period (what a held-input filter of it should follow)."""
        return self._tau_ext.copy()

    def _instant_external_torque(self) -> Array:
        force = np.where(self.data.efc_type == mujoco.mjtConstraint.mjCNSTR_LIMIT_JOINT, 0.0,
                         self.data.efc_force)
        out = np.zeros(self.model.nv)
        if len(force):
            mujoco.mj_mulJacTVec(self.model, self.data, out, force)
        return out[: self.n] + self.data.qfrc_applied[: self.n]

    # -- stepping ----------------------------------------------------------------------
    def step(self, tau: Any) -> None:
        """Hold the drive torques ``tau`` [Nm] (clipped to the limits) for one sample period."""
        tau = vector(tau, self.n, "tau")
        self.data.ctrl[: self.n] = tau
        self.tau = np.clip(tau, -self.robot.effort_limit, self.robot.effort_limit)
        total = np.zeros(self.n)
        for _ in range(self.substeps):
            if self.imperfect is not None:  # the drives' own friction: not an external torque
                self.data.ctrl[: self.n] = tau - self.imperfect.friction(self.data.qvel[: self.n])
            self.data.qfrc_applied[:] = 0.0
            for agent in self.agents:
                agent.apply(self)
            mujoco.mj_step(self.model, self.data)
            total += self._instant_external_torque()
        self._tau_ext = total / self.substeps
        mujoco.mj_forward(self.model, self.data)

    def measure(self) -> tuple[Array, Array, Array]:
        """What the sensors report now: q [rad], dq [rad/s], applied tau [Nm]."""
        nz, q, dq, tau = self.noise, self.q, self.dq, self.tau.copy()
        if self.imperfect is not None:
            tau = self.imperfect.measured(tau)
        if nz.encoder_resolution > 0:
            q = np.round(q / nz.encoder_resolution) * nz.encoder_resolution
        if nz.velocity_std > 0:
            dq = dq + self._rng.normal(0.0, nz.velocity_std, self.n)
        if nz.torque_std > 0:
            tau = tau + self._rng.normal(0.0, nz.torque_std, self.n)
        return q, dq, tau

    def run(self, duration: float, controller: Controller, progress: bool = False,
            on_sample: Callable[[World], None] | None = None) -> Recording:
        """Run the closed loop for ``duration`` [s] and record every sample.

        At each sample the controller sees the true state and returns drive torques, held
        until the next sample; the recording holds what the sensors gave, plus the truth.
        """
        steps = round(scalar(duration, "duration [s]", 0.0, strict=True) / self.dt)
        rec = Recording(self.n)
        tau = controller(self)
        for _ in bar(range(steps + 1), "simulate", progress):
            self.tau = np.clip(tau, -self.robot.effort_limit, self.robot.effort_limit)
            rec.add(self)
            if on_sample is not None:
                on_sample(self)
            if len(rec.t) > steps:
                break
            self.step(tau)
            tau = controller(self)
        return rec


def camera_quat(xyaxes: Array) -> list[float]:
    """MuJoCo quaternion (w, x, y, z) of a camera frame given by its x and y axes (6,)."""
    x, y = xyaxes[:3], xyaxes[3:]
    quat = Rotation.from_matrix(np.column_stack([x, y, np.cross(x, y)])).as_quat()
    return [quat[3], quat[0], quat[1], quat[2]]


Controller = Callable[[World], Array]


@dataclass
class Recording:
    """Sampled signals of a run: what sensors gave, and the ground truth beside.

    Attributes:
        t: sample times [s]; q, dq, tau: measured (N, n); tau_ext: true external torque (N, n).
        truth: agents' ground-truth columns, each (N,).
    """

    n: int
    t: list[float] = field(default_factory=list)
    q: list[Array] = field(default_factory=list)
    dq: list[Array] = field(default_factory=list)
    tau: list[Array] = field(default_factory=list)
    tau_ext: list[Array] = field(default_factory=list)
    truth: dict[str, list[float]] = field(default_factory=dict)

    def add(self, world: World) -> None:
        """Append the world's current sample."""
        q, dq, tau = world.measure()
        self.t.append(world.t)
        self.q.append(q)
        self.dq.append(dq)
        self.tau.append(tau)
        self.tau_ext.append(world.external_torque())
        for agent in world.agents:
            for key, value in agent.truth(world).items():
                self.truth.setdefault(key, []).append(value)

    def columns(self) -> dict[str, Array]:
        """Everything as named columns: t, q1.., dq1.., tau1.., tau_ext1.., truth..."""
        cols: dict[str, Array] = {"t": np.array(self.t)}
        for name, rows in (("q", self.q), ("dq", self.dq), ("tau", self.tau), ("tau_ext", self.tau_ext)):
            arr = np.array(rows)
            for j in range(self.n):
                cols[f"{name}{j + 1}"] = arr[:, j]
        cols.update({k: np.array(v) for k, v in self.truth.items()})
        return cols

    def array(self, name: str) -> Array:
        """One signal as an array: "t" (N,), "q"/"dq"/"tau"/"tau_ext" (N, n), or a truth column."""
        if name in ("q", "dq", "tau", "tau_ext"):
            return np.array(getattr(self, name))
        return np.array(self.t if name == "t" else self.truth[name])


# -- agents ------------------------------------------------------------------------------
