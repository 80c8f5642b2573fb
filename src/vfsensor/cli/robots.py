"""``vfsensor robots``: the robots known by name, their arm chain and what each locks."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("robots", help="list the robots --robot knows by name",
                       description="The bundled robots and the arms of example-robot-data "
                                   "(pip install example-robot-data), each loaded to show its arm chain, locked "
                                   "joints and simulated camera; any other arm: --robot path/to/robot.urdf.")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> None:
    import logging

    from vfsensor.model import RobotModel
    from vfsensor.robots import BUNDLED, NAMED, example_robot_data
    from vfsensor.sim.world import kinect_pose

    folder = example_robot_data()
    log = logging.getLogger("vfsensor")
    level, log.level = log.level, logging.ERROR  # the lock notices are what this lists
    try:
        for name, text in {**BUNDLED, **{k: v.description for k, v in NAMED.items()}}.items():
            if name in NAMED and folder is None:
                print(f"{name:9s} {text}: needs pip install example-robot-data")
                continue
            robot = RobotModel(name)
            locked = ", ".join(f"{k}={v:g}" for k, v in robot.locked.items()) or "nothing"
            position, _ = kinect_pose(robot)
            print(f"{name:9s} {text}: {robot.n} joints {robot.joint_names[0]}..{robot.joint_names[-1]}, "
                  f"locks {locked}, camera at ({', '.join(f'{v:.2f}' for v in position)}) m; {robot.urdf_path}")
    finally:
        log.level = level
