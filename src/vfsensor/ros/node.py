"""``vfsensor-ros2``: the sensor as a live ROS 2 node (needs ROS 2's rclpy, sourced).

Subscribes to ``sensor_msgs/msg/JointState`` and publishes the topics of
``vfsensor.ros.adapter`` (those a result bag holds), through ``SensorAdapter``: the same code
the bag path runs and the offline tests cover. This module is the only one importing rclpy.

    vfsensor-ros2 --robot lwr4 --joint-states /joint_states --gain 50 [--ros-args ...]
"""

from __future__ import annotations

import argparse
import gc
import importlib
import importlib.util
import sys
from typing import Any

import numpy as np

from vfsensor.errors import VfsensorError
from vfsensor.ros.adapter import LATCHED, Make, SensorAdapter


def rclpy_factory() -> Make:
    """``make(msgtype, **fields)`` for the ROS 2 Python message classes."""
    classes: dict[str, Any] = {}

    def make(msgtype: str, **fields: Any) -> Any:
        cls = classes.get(msgtype)
        if cls is None:
            package, _, name = msgtype.split("/")
            cls = classes[msgtype] = getattr(importlib.import_module(f"{package}.msg"), name)
        types = cls.get_fields_and_field_types()
        for key, value in fields.items():
            if isinstance(value, np.ndarray):
                fields[key] = value.tolist()
            elif types.get(key) in ("octet", "byte") and isinstance(value, int):
                fields[key] = bytes([value])
        return cls(**fields)

    return make


def main(argv: list[str] | None = None) -> int:
    """Run the node until interrupted; returns the exit status."""
    parser = argparse.ArgumentParser(prog="vfsensor-ros2", description=(
        "The virtual force sensor as a ROS 2 node: JointState in; residual, detection, contact wrenches, "
        "points, markers, /robot_description, /tf_static, /tf and (with foxglove_msgs) /vfsensor/robot out."))
    parser.add_argument("--robot", default="lwr4", help="bundled robot (lwr4, planar3r) or a URDF path")
    parser.add_argument("--joint-states", default="/joint_states", help="JointState topic (default /joint_states)")
    parser.add_argument("--gain", type=float, default=50.0, help="observer gain K_I [1/s] (default 50)")
    parser.add_argument("--calibration", default=None, metavar="CAL.toml",
                        help="a calibration of this robot from free motion (vfsensor calibrate)")
    parser.add_argument("--tolerance", type=float, default=0.0,
                        help="stamp tolerance [s] for joints split across publishers (default 0)")
    parser.add_argument("--tf-rate", type=float, default=50.0, help="/tf and marker rate [Hz] (default 50)")
    parser.add_argument("--force-scale", type=float, default=0.01, help="arrow length per force [m/N]")
    argv = sys.argv[1:] if argv is None else argv
    ros_args = argv[argv.index("--ros-args"):] if "--ros-args" in argv else []
    args = parser.parse_args(argv[:len(argv) - len(ros_args)])
    try:
        import rclpy
        from rclpy.qos import DurabilityPolicy, QoSProfile
        from sensor_msgs.msg import JointState
    except ImportError:
        print("vfsensor-ros2: error: needs ROS 2's rclpy: source your ROS 2 setup (e.g. "
              "/opt/ros/jazzy/setup.bash) first; offline, use 'vfsensor estimate BAG'", file=sys.stderr)
        return 1
    from vfsensor.sensor import VirtualForceSensor

    # /vfsensor/robot (the meshes for Foxglove) needs ROS 2's foxglove_msgs package
    scene = importlib.util.find_spec("foxglove_msgs") is not None
    try:
        sensor = VirtualForceSensor(args.robot, gain=args.gain, calibration=args.calibration)
        make = rclpy_factory()
        adapter = SensorAdapter(sensor, make, args.joint_states, args.tolerance, tf_rate=args.tf_rate,
                                force_scale=args.force_scale, scene=scene)
    except VfsensorError as exc:
        print(f"vfsensor-ros2: error: {exc}", file=sys.stderr)
        return 1
    rclpy.init(args=["vfsensor-ros2", *ros_args])
    node = rclpy.create_node("vfsensor")
    publishers: dict[str, Any] = {}
    latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)

    def on_joint_state(msg: Any) -> None:
        try:
            outputs = adapter.on_joint_state(msg, node.get_clock().now().nanoseconds)
        except VfsensorError as exc:
            node.get_logger().error(str(exc))
            return
        for topic, _, out in outputs:
            publisher = publishers.get(topic)
            if publisher is None:
                publisher = publishers[topic] = node.create_publisher(
                    type(out), topic, latched if topic in LATCHED else 10)
            publisher.publish(out)

    node.create_subscription(JointState, args.joint_states, on_joint_state, 100)
    node.get_logger().info(f"vfsensor: {sensor.robot.name}, joints {', '.join(sensor.robot.joint_names)} "
                           f"from {args.joint_states}"
                           + ("" if scene else "; no foxglove_msgs package: /vfsensor/robot is not published"))
    # what is built is built: Python's full collections during the spin skip it (with a sensor
    # built, a full collection traverses it in 10-14 ms, ten control cycles)
    gc.freeze()
    try:
        rclpy.spin(node)
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
