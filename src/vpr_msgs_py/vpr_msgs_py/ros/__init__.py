"""The rclpy glue the vpr nodes share: the lifecycle base class (`managed_node`), their `main()`
(`node_main`), parameter tables declared on a node (`parameters`) and diagnostics published as
diagnostic_msgs (`diagnostics`). Everything else in vpr_msgs_py imports without rclpy."""
