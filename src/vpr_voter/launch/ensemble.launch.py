"""ros2 launch vpr_voter ensemble.launch.py bag:=/path/to/bags/corridor [rule:=condorcet] [rate:=10]

The live ensemble for users with `ros2 launch`: hog and sad on the bag's reference map, the paper's
eight techniques replayed from a ballots bag (`ballots:=`, optional), the voter, and the bag player.
vpr-launch (src/vpr_voter/launch/corridor.yaml) starts the same graph without ros2.
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

PAPER_EIGHT = ["AMOSNet", "HOG", "AlexNet_VPR", "HybridNet", "NetVLAD", "RegionVLAD", "CoHOG", "CALC"]


def nodes(context):
    bag = LaunchConfiguration("bag").perform(context)
    ballots = LaunchConfiguration("ballots").perform(context)
    rule = LaunchConfiguration("rule").perform(context)
    rate = LaunchConfiguration("rate").perform(context)
    techniques = [("hog", {"technique": "hog", "reference": bag}), ("sad", {"technique": "sad", "reference": bag})]
    if ballots:
        techniques += [(name.lower(), {"technique": "precomputed", "label": name, "matrix_path": ballots,
                                       "reference_set": "corridor/ref"}) for name in PAPER_EIGHT]
    actions = [Node(package="vpr_technique_nodes", executable="technique", name=name,
                    parameters=[{**params, "image_qos": "reliable"}])  # the player is reliable: lose no frame
               for name, params in techniques]
    actions.append(Node(package="vpr_voter", executable="voter", name="voter",
                        parameters=[{"rule": rule, "timeout": 2.0}]))
    actions.append(Node(package="vpr_voter", executable="play", name="vpr_play",
                        arguments=[bag, "--rate", rate, "--wait-for", str(len(techniques))]))
    return actions


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument("bag", description="dataset bag written by vpr-import (e.g. bags/corridor)"),
        DeclareLaunchArgument("ballots", default_value="", description="ballots bag to replay (e.g. bags/corridor_ballots)"),
        DeclareLaunchArgument("rule", default_value="condorcet"),
        DeclareLaunchArgument("rate", default_value="10"),
        OpaqueFunction(function=nodes),
    ])
