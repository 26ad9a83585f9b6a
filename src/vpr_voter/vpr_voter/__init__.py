"""vpr_voter: the voter node of the VPR ensemble, the voting core it shares with the offline tools, and those tools.

Folders, in the order a frame meets them (the README's diagram):
- `node/`: the voter node, an rclpy lifecycle shell around a ROS-free core (ballot synchroniser, vote, stages);
- `voting/`: the voting core, the rules and their numba kernels (no ROS);
- `stages/`: after the rule: sequence stage, confidence and calibration, pose and covariance (no ROS);
- `graph/`: the live graph's tools: its config, `vpr-launch`, `vpr-play`, `vpr-smoke`;
- offline: `importers/` (`vpr-import`: datasets and robot bags into bags) and `evaluation/` (`vpr-evaluate`,
  `vpr-ballots`: the same core over recorded bags, metrics, report).
Only the node shell and the graph tools use rclpy; every other module imports without ROS.
"""
