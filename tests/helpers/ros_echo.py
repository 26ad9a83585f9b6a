"""Test helper: subscribe to TOPIC with type PKG/msg/NAME and print each message as one JSON line.

    python ros_echo.py TOPIC vpr_msgs/msg/Ballot [COUNT]
"""
from __future__ import annotations

import array
import importlib
import json
import sys

import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy


def to_plain(msg):
    if hasattr(msg, "get_fields_and_field_types"):
        return {name: to_plain(getattr(msg, name)) for name in msg.get_fields_and_field_types()}
    if isinstance(msg, (list, tuple, array.array)):
        return [to_plain(v) for v in msg]
    if hasattr(msg, "tolist"):
        return msg.tolist()
    return msg


def main() -> int:
    topic, type_name = sys.argv[1], sys.argv[2]
    count = int(sys.argv[3]) if len(sys.argv) > 3 else 1
    package, _, name = type_name.split("/")
    msg_type = getattr(importlib.import_module(f"{package}.msg"), name)
    rclpy.init()
    node = rclpy.create_node("ros_echo")
    seen = []

    def on_msg(msg):
        seen.append(msg)
        print(json.dumps(to_plain(msg)), flush=True)

    node.create_subscription(msg_type, topic, on_msg, QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    print("READY", flush=True)
    while len(seen) < count:
        rclpy.spin_once(node, timeout_sec=0.1)
    node.destroy_node()
    rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
