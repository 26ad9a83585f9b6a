"""vpr_voter: voting rules, the ballot synchroniser and the voter node of the VPR ensemble.

The cores (`rules`, `synchroniser`, `evaluation`) import no ROS; the node modules are thin rclpy shells.
"""
