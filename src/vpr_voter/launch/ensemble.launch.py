"""ros2 launch vpr_voter ensemble.launch.py bag:=BAG [ballots:=BAG] [rule:=condorcet] [rate:=10]
       [namespace:=/robot1] [player:=vpr-play|ros2bag] [config:=FILE.yaml]

The live ensemble with `ros2 launch`: the graph that vpr_voter.graph.config builds from a config (default:
corridor.yaml beside this file: hog and sad on the bag's reference map, the paper's eight techniques
replayed from the ballots bag, the voter, and the vpr-play player), with the launch arguments given
here in place of the config's. `vpr-launch CONFIG.yaml` starts the same graph without ros2.

player:=ros2bag starts no player: the techniques subscribe to the bag's compressed queries and the
launch logs the `ros2 bag play` command that feeds them (run it once the techniques have started).
"""
import shlex
from pathlib import Path

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, LogInfo, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from vpr_voter.graph.config import build, load_config, with_overrides

CONFIG = Path(__file__).resolve().parent / "corridor.yaml"
ARGUMENTS = {
    "config": f"the graph's config (default: {CONFIG.name} beside this file)",
    "bag": "dataset bag to play (e.g. bags/corridor; default: the config's)",
    "ballots": "ballots bag the precomputed techniques replay (e.g. bags/corridor_ballots; default: the config's)",
    "rule": "voting rule (default: the config's)",
    "rate": "frames per second of vpr-play (default: the config's)",
    "namespace": "namespace of every node, e.g. /robot1 (default: the config's, none)",
    "player": "vpr-play (a player node) or ros2bag (no player: play the bag with the logged command)",
}


def graph_actions(context):
    values = {name: LaunchConfiguration(name).perform(context) for name in ARGUMENTS}
    config_path = Path(values.pop("config") or CONFIG)
    graph = build(with_overrides(load_config(config_path), **values), base=config_path.parent)
    actions = [Node(package=node.package, executable=node.executable, name=node.name,
                    namespace=node.namespace or None, parameters=[dict(node.parameters)],
                    remappings=list(node.remappings), arguments=list(node.arguments))
               for node in graph.nodes]
    if graph.ros2_bag_play:
        actions.append(LogInfo(msg=f"play the queries with: {shlex.join(graph.ros2_bag_play)}"))
    return actions


def generate_launch_description():
    return LaunchDescription([
        *(DeclareLaunchArgument(name, default_value="", description=text) for name, text in ARGUMENTS.items()),
        OpaqueFunction(function=graph_actions),
    ])
