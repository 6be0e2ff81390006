rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    cartesio.backend: kinematic
    cartesio.controller: ik
    cartesio.git: 73b769ec034cb8aa9a4c31459442ed054e983d84
    cartesio.rate: '1000'
    cartesio.robot: robots/panda.yaml
    cartesio.stack: stacks/panda.yaml
    cartesio.state: closed
    cartesio.stats: '{"rows": 3001, "events": 7, "messages": 15610, "dropped": 0,
      "ring_records": 3008}'
    cartesio.version: 0.1.0
  duration:
    nanoseconds: 3000000000
  files:
  - duration:
      nanoseconds: 3000000000
    message_count: 15610
    path: panda.mcap
    starting_time:
      nanoseconds_since_epoch: 0
  message_count: 15610
  relative_file_paths:
  - panda.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 0
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 1
    topic_metadata:
      name: /cartesio/metadata
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/String
      type_description_hash: 
        RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18
  - message_count: 0
    topic_metadata:
      name: /cartesio/commands
      offered_qos_profiles: []
      serialization_format: cdr
      type: cartesio_msgs/msg/Command
      type_description_hash: 
        RIHS01_b5334997e68524455e4da24052e42fb600df7f32dc35e9e042bd67c52aeac228
  - message_count: 0
    topic_metadata:
      name: /cartesio/behavior/transitions
      offered_qos_profiles: []
      serialization_format: cdr
      type: cartesio_msgs/msg/BehaviorTransition
      type_description_hash: 
        RIHS01_3fc5dafe0df49ae356a7238704c032b732f203ebe5d49b2b1dca909dd09021ef
  - message_count: 3001
    topic_metadata:
      name: /joint_states
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/JointState
      type_description_hash: 
        RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
  - message_count: 3001
    topic_metadata:
      name: /cartesio/state
      offered_qos_profiles: []
      serialization_format: cdr
      type: cartesio_msgs/msg/RobotState
      type_description_hash: 
        RIHS01_0a42968e138459bd6a23665618528339efa1330319f1c7b09dc3db21a6e3ca4c
  - message_count: 3001
    topic_metadata:
      name: /cartesio/timing
      offered_qos_profiles: []
      serialization_format: cdr
      type: cartesio_msgs/msg/LoopTiming
      type_description_hash: 
        RIHS01_35ea6c3f5d94f1989b30341f6dc2c9cf4d1dd52c4fb95e28cccf269445ca5752
  - message_count: 3001
    topic_metadata:
      name: /cartesian/EndEffector/state
      offered_qos_profiles: []
      serialization_format: cdr
      type: cartesio_msgs/msg/TaskState
      type_description_hash: 
        RIHS01_d072db93d9a02699e3a011cf03f455f63397aeba5cf4dc27507210d58a0a3e1d
  - message_count: 301
    topic_metadata:
      name: /cartesian/EndEffector/current_reference
      offered_qos_profiles: []
      serialization_format: cdr
      type: geometry_msgs/msg/PoseStamped
      type_description_hash: 
        RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8
  - message_count: 3001
    topic_metadata:
      name: /cartesian/Postural/state
      offered_qos_profiles: []
      serialization_format: cdr
      type: cartesio_msgs/msg/TaskState
      type_description_hash: 
        RIHS01_d072db93d9a02699e3a011cf03f455f63397aeba5cf4dc27507210d58a0a3e1d
  - message_count: 301
    topic_metadata:
      name: /tf
      offered_qos_profiles: []
      serialization_format: cdr
      type: tf2_msgs/msg/TFMessage
      type_description_hash: 
        RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087
  - message_count: 1
    topic_metadata:
      name: /robot_description
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/String
      type_description_hash: 
        RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18
  - message_count: 1
    topic_metadata:
      name: /tf_static
      offered_qos_profiles: []
      serialization_format: cdr
      type: tf2_msgs/msg/TFMessage
      type_description_hash: 
        RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087
  version: 9
