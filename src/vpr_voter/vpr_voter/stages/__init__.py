"""The stages after the voting rule, shared by the voter and the evaluator: the sequence stage over recent
frames (`sequence`), the confidence a decision is published with (`raw_confidence`, `calibration`), and
the pose of the decided place with its covariance (`pose_estimate`, over `geometry`). No ROS import."""
