"""`vpr-smoke`: one process publishes a vpr_msgs/Ballot, a second process receives it and prints it.

A check that the interfaces, rclpy and Fast DDS work together across processes.
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import time

TOPIC = "/vpr/smoke/ballot"


def listen(timeout: float = 20.0) -> int:
    """Print the first Ballot received on TOPIC and exit 0 (1 after `timeout` seconds)."""
    import rclpy
    from vpr_msgs.msg import Ballot

    rclpy.init()
    node = rclpy.create_node("vpr_smoke_listener")
    received = []
    node.create_subscription(Ballot, TOPIC, received.append, 10)
    deadline = time.monotonic() + timeout
    while not received and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.1)
    if received:
        msg = received[0]
        print(f"received ballot of '{msg.technique}' ids={list(msg.ids)} scores={[round(s, 3) for s in msg.scores]}")
    node.destroy_node()
    rclpy.shutdown()
    return 0 if received else 1


def main(argv: list[str] | None = None) -> int:
    import rclpy
    from rclpy.utilities import remove_ros_args

    parser = argparse.ArgumentParser(prog="vpr-smoke", description=__doc__.splitlines()[0])
    parser.add_argument("role", nargs="?", choices=["talk", "listen"], default="talk")
    args = parser.parse_args(remove_ros_args(argv if argv is not None else sys.argv)[1:])
    if args.role == "listen":
        return listen()
    from vpr_msgs.msg import Ballot

    listener = subprocess.Popen([sys.executable, "-m", "vpr_voter.graph.smoke", "listen"])
    rclpy.init()
    node = rclpy.create_node("vpr_smoke_talker")
    publisher = node.create_publisher(Ballot, TOPIC, 10)
    msg = Ballot(technique="smoke", reference_set="smoke/ref", ids=[3, 1, 2], scores=[0.9, 0.5, 0.1])
    try:
        while listener.poll() is None:
            msg.header.stamp = node.get_clock().now().to_msg()
            publisher.publish(msg)
            rclpy.spin_once(node, timeout_sec=0.2)
    finally:
        node.destroy_node()
        rclpy.shutdown()
    print("smoke:", "ok" if listener.returncode == 0 else "FAILED: no ballot arrived")
    return listener.returncode


if __name__ == "__main__":
    sys.exit(main())
