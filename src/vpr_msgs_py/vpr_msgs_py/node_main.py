"""The `main()` every vpr node shares: --help, rclpy init, spin until Ctrl-C or shutdown, clean exit.

rclpy is imported only when a node runs, so this module stays importable without ROS.
"""
from __future__ import annotations

import argparse
import sys
from typing import Callable, Sequence


def run_node(create: Callable[[], object], prog: str, description: str, parameters: Sequence[tuple[str, str]],
             argv: list[str] | None = None) -> int:
    """Parse --help (listing the ROS parameters), then create the node and spin it."""
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.utilities import remove_ros_args

    argv = sys.argv if argv is None else argv
    epilog = "ROS parameters (set with --ros-args -p NAME:=VALUE):\n" + "\n".join(
        f"  {name:<18} {text}" for name, text in parameters)
    parser = argparse.ArgumentParser(prog=prog, description=description, epilog=epilog,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.parse_args(remove_ros_args(argv)[1:])
    rclpy.init(args=argv)
    node = None
    try:
        node = create()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except SystemExit as stop:
        return int(stop.code or 0)
    finally:
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return 0
