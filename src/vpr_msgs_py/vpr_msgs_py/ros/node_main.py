"""The `main()` every vpr node shares: --help from the node's parameter table, rclpy init, the node's
start (a bad parameter or input ends it with one FATAL line and exit code 2), autostart of a managed
node (configure, then activate), spin until Ctrl-C or shutdown, clean exit.
"""
from __future__ import annotations

import argparse
import sys
from typing import Callable

import rclpy
import rclpy.logging
from rclpy.executors import ExternalShutdownException
from rclpy.lifecycle import TransitionCallbackReturn
from rclpy.utilities import remove_ros_args

EXIT_BAD_INPUT = 2


class NodeStartError(RuntimeError):
    """A node cannot start (a parameter, file or input it cannot use); the message says what to do."""


def fatal(prog: str, text: str) -> int:
    """Log one FATAL line and return the bad-input exit code."""
    rclpy.logging.get_logger(prog).fatal(text)
    return EXIT_BAD_INPUT


def run_node(create: Callable[[], object], prog: str, description: str, help_text: str,
             argv: list[str] | None = None) -> int:
    """Parse --help, then create the node, autostart it when it asks for that, and spin it.

    `create()` may raise NodeStartError or a ValueError (ParameterError) naming the problem. A managed
    node exposes `autostart` (bool) and `start_failure` (the reason a transition failed, already logged
    as its one FATAL line, or "")."""
    argv = sys.argv if argv is None else argv
    parser = argparse.ArgumentParser(prog=prog, description=description, epilog=help_text,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.parse_args(remove_ros_args(argv)[1:])
    rclpy.init(args=argv)
    node = None
    try:
        try:
            node = create()
        except (NodeStartError, ValueError) as error:
            return fatal(prog, str(error))
        if getattr(node, "autostart", False):
            for transition in (node.trigger_configure, node.trigger_activate):
                try:
                    succeeded = transition() == TransitionCallbackReturn.SUCCESS
                except Exception:
                    if not rclpy.ok():  # Ctrl-C while configuring (e.g. while rules compile): a clean stop
                        return 0
                    raise
                if not succeeded:  # a managed node's fail_start logged the reason already: once is enough
                    if getattr(node, "start_failure", ""):
                        return EXIT_BAD_INPUT
                    return fatal(prog, "the node failed to start")
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            close = getattr(node, "close", None)
            if close is not None:
                close()
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return 0
