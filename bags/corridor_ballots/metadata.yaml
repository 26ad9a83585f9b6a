rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data: null
  duration:
    nanoseconds: 11000000000
  files:
  - duration:
      nanoseconds: 11000000000
    message_count: 999
    path: corridor_ballots.mcap
    starting_time:
      nanoseconds_since_epoch: 1600000000000000000
  message_count: 999
  relative_file_paths:
  - corridor_ballots.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1600000000000000000
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 888
    topic_metadata:
      name: /vpr/ballots
      offered_qos_profiles: ''
      serialization_format: cdr
      type: vpr_msgs/msg/Ballot
      type_description_hash: 
        RIHS01_2f7cf81171fd7cccb17d7cd092951af1307bcbe34087e054917308d4b02817fe
  - message_count: 111
    topic_metadata:
      name: /vpr/ground_truth
      offered_qos_profiles: ''
      serialization_format: cdr
      type: vpr_msgs/msg/GroundTruth
      type_description_hash: 
        RIHS01_0874c0f12787117fedba308b32e4b4f168dd1baa738099a199322769cf666f91
  version: 8
