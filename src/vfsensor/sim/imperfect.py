"""A simulated robot that differs from its URDF as a real one does.

A real arm is not its description: its drives have joint friction and rotor inertia, its
links weigh 10-20 % more or less than the vendor's averaged model says, it carries a tool
the URDF lacks, its torque sensors have offsets, and a motor-current robot's torque
constants are off. ``Imperfections`` draws such a robot from a seed and builds it into the
MuJoCo world; the recorded signals show it, the external-torque truth does not (friction and
rotor inertia are the drive's own, not external).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pinocchio as pin
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from vfsensor.model import RobotModel
from vfsensor.observer import JointFriction, MomentumObserver

Array = NDArray[np.float64]
SMOOTHING = 0.01  # [rad/s] the Coulomb term's tanh velocity (as JointFriction's default), at least
SUBSTEP = 2.5e-4  # [s] the world's physics step (1 kHz samples, 4 RK4 steps each)


@dataclass(frozen=True)
class Imperfections:
    """How the simulated robot differs from its URDF (the truth a calibration should find).

    Attributes:
        seed: the seed it was drawn from.
        current: True for a motor-current robot (torque = current x a nominal constant):
            its measured torque includes rotor inertia and is scaled by a constant error.
        coulomb: (n,) Coulomb friction [Nm], smoothed by tanh(dq / smoothing).
        viscous: (n,) viscous friction [Nm s/rad].
        rotor_inertia: (n,) reflected rotor inertia [kg m^2] (0 for a torque-sensor robot).
        offset: (n,) torque sensor offset [Nm], added to the measurement.
        torque_scale: (n,) measured torque / true torque (1 for a torque-sensor robot).
        mass_scale: (n,) each link's mass and inertia times this.
        com_shift: (n, 3) each link's centre of mass moved by this [m], link frame.
        tool_mass: mass [kg] of a tool on the last link that the URDF lacks.
        tool_com: (3,) its centre of mass [m], last link frame.
        tool_inertia: (3,) its principal inertia about its centre of mass [kg m^2].
        smoothing: (n,) [rad/s] the Coulomb term's tanh velocity: 0.01 rad/s, or wider where
            the friction's slope at rest (coulomb / smoothing) would make the explicit physics
            step unstable on a light link (a chatter no drive has).
    """

    seed: int
    current: bool
    coulomb: Array
    viscous: Array
    rotor_inertia: Array
    offset: Array
    torque_scale: Array
    mass_scale: Array
    com_shift: Array
    tool_mass: float
    tool_com: Array
    tool_inertia: Array
    smoothing: Array

    @classmethod
    def draw(cls, robot: RobotModel, seed: int, current: bool = False) -> Imperfections:
        """A random imperfect copy of ``robot``: friction up to a few % of the effort limit,
        links 10-20 % off, a 0.2-1 kg tool 5-10 cm from the flange, offsets up to 0.3 Nm,
        and for ``current`` robots rotor inertia and torque constants 5-10 % off."""
        rng = np.random.default_rng(seed)
        n = robot.n
        size = np.where(robot.effort_limit > 0, robot.effort_limit, 50.0)  # [Nm] the drive's size
        coulomb = rng.uniform(0.005, 0.015, n) * size * (2.0 if current else 1.0)
        viscous = rng.uniform(0.5, 1.5, n) * coulomb
        rotor = rng.uniform(0.5, 1.5, n) * 2e-3 * size if current else np.zeros(n)
        offset = rng.uniform(-0.3, 0.3, n)
        scale = 1.0 + rng.choice([-1.0, 1.0], n) * rng.uniform(0.05, 0.10, n) if current else np.ones(n)
        mass_scale = 1.0 + rng.choice([-1.0, 1.0], n) * rng.uniform(0.10, 0.20, n)
        com_shift = rng.uniform(-0.01, 0.01, (n, 3))
        tool_mass = float(rng.uniform(0.2, 1.0))
        tool_com = np.array([*rng.uniform(-0.03, 0.03, 2), rng.uniform(0.05, 0.10)])
        tool_inertia = np.full(3, 0.4 * tool_mass * 0.04**2)  # a 4 cm ball's
        inertia = np.diag(robot.mass_matrix(np.clip(np.zeros(n), robot.lower, robot.upper))) + rotor
        smoothing = np.maximum(SMOOTHING, 4.0 * coulomb * SUBSTEP / inertia)  # slope * step / inertia <= 1/4
        return cls(seed, current, coulomb, viscous, rotor, offset, scale, mass_scale, com_shift,
                   tool_mass, tool_com, tool_inertia, smoothing)

    def build(self, spec: mujoco.MjSpec, robot: RobotModel) -> None:
        """Make the MuJoCo robot of ``spec`` this imperfect one (inertias, tool, rotor inertia)."""
        for i in range(1, robot.n + 1):
            body = spec.body(robot.link_names[i])
            s = float(self.mass_scale[i - 1])
            body.mass = body.mass * s
            body.fullinertia = np.asarray(body.fullinertia) * s
            body.ipos = np.asarray(body.ipos) + self.com_shift[i - 1]
            spec.joint(robot.joint_names[i - 1]).armature = float(self.rotor_inertia[i - 1])
        spec.body(robot.link_names[robot.n]).add_body(
            name="unmodelled_tool", pos=list(self.tool_com), mass=self.tool_mass,
            inertia=list(self.tool_inertia), explicitinertial=True)

    def friction(self, dq: Array) -> Array:
        """The drives' friction torque [Nm] (n,) opposing joint velocities dq [rad/s]."""
        return self.viscous * dq + self.coulomb * np.tanh(dq / self.smoothing)

    def measured(self, tau: Array) -> Array:
        """What the torque sensing reports [Nm] when the drives apply ``tau`` [Nm]."""
        return self.torque_scale * tau + self.offset

    def observer(self, world: Any, gain: Any = 50.0) -> MomentumObserver:
        """The observer that knows this robot exactly: the inertias of ``world``'s compiled
        MuJoCo bodies (each link with what is fixed to it, the tool included), the rotor
        inertia, friction, offsets and scale. Its residual on the recorded signals is the
        floor a calibration can reach: the sensor noise as it shows in the residual."""
        robot: RobotModel = world.robot
        inertias = []
        for i in range(1, robot.n + 1):
            body = world.link_body[i]
            R = Rotation.from_quat(world.model.body_iquat[body], scalar_first=True).as_matrix()
            inertias.append(pin.Inertia(float(world.model.body_mass[body]), np.array(world.model.body_ipos[body]),
                                        R @ np.diag(world.model.body_inertia[body]) @ R.T))
        true = robot.with_inertias(inertias)
        true.pin.armature = self.rotor_inertia.copy()
        friction = JointFriction(self.viscous, self.coulomb, self.smoothing, offset=self.offset / self.torque_scale)
        return MomentumObserver(true, gain, friction, torque_scale=1.0 / self.torque_scale)

    def save(self, path: str | Path) -> Path:
        """Write the true values as TOML beside a simulated log (units as the attributes)."""
        from vfsensor.io.toml import write_toml

        values: dict[str, Any] = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in asdict(self).items()}
        return write_toml(path, {"imperfections": values})
