"""The voter node: its rclpy lifecycle shell (`voter_node`) around a ROS-free core (`core`: the ballot
`synchroniser`, the vote, the stages), its ROS interface as data (`interface`), the messages and
diagnostics it publishes (`messages`, `diagnostics`, `latency`)."""
