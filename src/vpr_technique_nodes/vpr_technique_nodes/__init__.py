"""vpr_technique_nodes: VPR techniques (ROS-free cores) and the rclpy node that runs one of them."""
