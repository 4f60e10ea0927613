rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 1600000000
  starting_time:
    nanoseconds_since_epoch: 0
  message_count: 814
  topics_with_message_count:
    - topic_metadata:
        name: /clock
        type: rosgraph_msgs/msg/Clock
        serialization_format: cdr
        offered_qos_profiles: []
        type_description_hash: RIHS01_692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564
      message_count: 81
    - topic_metadata:
        name: /diagnostics
        type: diagnostic_msgs/msg/DiagnosticArray
        serialization_format: cdr
        offered_qos_profiles:
          - history: unknown
            depth: 0
            reliability: reliable
            durability: volatile
            deadline:
              sec: 9223372036
              nsec: 854775807
            lifespan:
              sec: 9223372036
              nsec: 854775807
            liveliness: automatic
            liveliness_lease_duration:
              sec: 9223372036
              nsec: 854775807
            avoid_ros_namespace_conventions: false
        type_description_hash: RIHS01_5a8a36efb05fb25070fa0fb3810290c0e6cd4862b54a8fb975a1ee8dc55a333e
      message_count: 7
    - topic_metadata:
        name: /can_demo/obstacle/base/action
        type: can_msgs/msg/Action
        serialization_format: cdr
        offered_qos_profiles: []
        type_description_hash: RIHS01_fd59fcaac59a89b27060bda55beccc7d03a0128c814089d879c58c9ad7db5c92
      message_count: 80
    - topic_metadata:
        name: /can_demo/obstacle/obstacle_0/action
        type: can_msgs/msg/Action
        serialization_format: cdr
        offered_qos_profiles:
          - history: unknown
            depth: 0
            reliability: reliable
            durability: volatile
            deadline:
              sec: 9223372036
              nsec: 854775807
            lifespan:
              sec: 9223372036
              nsec: 854775807
            liveliness: automatic
            liveliness_lease_duration:
              sec: 9223372036
              nsec: 854775807
            avoid_ros_namespace_conventions: false
        type_description_hash: RIHS01_fd59fcaac59a89b27060bda55beccc7d03a0128c814089d879c58c9ad7db5c92
      message_count: 80
    - topic_metadata:
        name: /can_demo/obstacle/reward
        type: can_msgs/msg/StepReward
        serialization_format: cdr
        offered_qos_profiles:
          - history: unknown
            depth: 0
            reliability: reliable
            durability: volatile
            deadline:
              sec: 9223372036
              nsec: 854775807
            lifespan:
              sec: 9223372036
              nsec: 854775807
            liveliness: automatic
            liveliness_lease_duration:
              sec: 9223372036
              nsec: 854775807
            avoid_ros_namespace_conventions: false
        type_description_hash: RIHS01_011954f2e1e0e743b0c6beeff04c20e3b77da03a4c37b617e8afe40738324dbf
      message_count: 80
    - topic_metadata:
        name: /can_demo/obstacle/scene/end_effector_pose
        type: geometry_msgs/msg/PoseStamped
        serialization_format: cdr
        offered_qos_profiles:
          - history: unknown
            depth: 0
            reliability: reliable
            durability: volatile
            deadline:
              sec: 9223372036
              nsec: 854775807
            lifespan:
              sec: 9223372036
              nsec: 854775807
            liveliness: automatic
            liveliness_lease_duration:
              sec: 9223372036
              nsec: 854775807
            avoid_ros_namespace_conventions: false
        type_description_hash: RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8
      message_count: 81
    - topic_metadata:
        name: /can_demo/obstacle/scene/end_effector_tf
        type: geometry_msgs/msg/TransformStamped
        serialization_format: cdr
        offered_qos_profiles:
          - history: unknown
            depth: 0
            reliability: reliable
            durability: volatile
            deadline:
              sec: 9223372036
              nsec: 854775807
            lifespan:
              sec: 9223372036
              nsec: 854775807
            liveliness: automatic
            liveliness_lease_duration:
              sec: 9223372036
              nsec: 854775807
            avoid_ros_namespace_conventions: false
        type_description_hash: RIHS01_0a241f87d04668d94099cbb5ba11691d5ad32c2f29682e4eb5653424bd275206
      message_count: 81
    - topic_metadata:
        name: /can_demo/obstacle/scene/joint_states
        type: sensor_msgs/msg/JointState
        serialization_format: cdr
        offered_qos_profiles:
          - history: unknown
            depth: 0
            reliability: reliable
            durability: volatile
            deadline:
              sec: 9223372036
              nsec: 854775807
            lifespan:
              sec: 9223372036
              nsec: 854775807
            liveliness: automatic
            liveliness_lease_duration:
              sec: 9223372036
              nsec: 854775807
            avoid_ros_namespace_conventions: false
        type_description_hash: RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
      message_count: 81
    - topic_metadata:
        name: /can_demo/obstacle/scene/markers
        type: visualization_msgs/msg/MarkerArray
        serialization_format: cdr
        offered_qos_profiles:
          - history: unknown
            depth: 0
            reliability: reliable
            durability: volatile
            deadline:
              sec: 9223372036
              nsec: 854775807
            lifespan:
              sec: 9223372036
              nsec: 854775807
            liveliness: automatic
            liveliness_lease_duration:
              sec: 9223372036
              nsec: 854775807
            avoid_ros_namespace_conventions: false
        type_description_hash: RIHS01_86cb8800b6fb05b5eff1abd7a56f62a5641d3ae9a1c29e78e67e704f1d067dcf
      message_count: 81
    - topic_metadata:
        name: /can_demo/obstacle/state/obstacle_0
        type: can_msgs/msg/ObstacleState
        serialization_format: cdr
        offered_qos_profiles:
          - history: unknown
            depth: 0
            reliability: reliable
            durability: volatile
            deadline:
              sec: 9223372036
              nsec: 854775807
            lifespan:
              sec: 9223372036
              nsec: 854775807
            liveliness: automatic
            liveliness_lease_duration:
              sec: 9223372036
              nsec: 854775807
            avoid_ros_namespace_conventions: false
        type_description_hash: RIHS01_17d25d2e3afb336c53668d117f821c5a0e33976b6deca23cc24004286df6befd
      message_count: 81
    - topic_metadata:
        name: /can_demo/obstacle/state/robot
        type: can_msgs/msg/RobotState
        serialization_format: cdr
        offered_qos_profiles:
          - history: unknown
            depth: 0
            reliability: reliable
            durability: volatile
            deadline:
              sec: 9223372036
              nsec: 854775807
            lifespan:
              sec: 9223372036
              nsec: 854775807
            liveliness: automatic
            liveliness_lease_duration:
              sec: 9223372036
              nsec: 854775807
            avoid_ros_namespace_conventions: false
        type_description_hash: RIHS01_c20588081e243844cbb807bd351e73f7e9b66c409a0b901cde81dc8ccbdc15ed
      message_count: 81
  compression_format: ''
  compression_mode: ''
  relative_file_paths:
    - obstacle_0.mcap
  files:
    - path: obstacle_0.mcap
      starting_time:
        nanoseconds_since_epoch: 0
      duration:
        nanoseconds: 1600000000
      message_count: 814
  custom_data:
    recorder.recorded: '814'
    recorder.published: '814'
    recorder.lost: '0'
    recorder.topics: '{"/can_demo/obstacle/base/action": {"lost": 0, "published": 80, "recorded": 80}, "/can_demo/obstacle/obstacle_0/action": {"lost": 0, "published": 80, "recorded": 80}, "/can_demo/obstacle/reward": {"lost": 0, "published": 80, "recorded": 80}, "/can_demo/obstacle/scene/end_effector_pose": {"lost": 0, "published": 81, "recorded": 81}, "/can_demo/obstacle/scene/end_effector_tf": {"lost": 0, "published": 81, "recorded": 81}, "/can_demo/obstacle/scene/joint_states": {"lost": 0, "published": 81, "recorded": 81}, "/can_demo/obstacle/scene/markers": {"lost": 0, "published": 81, "recorded": 81}, "/can_demo/obstacle/state/obstacle_0": {"lost": 0, "published": 81, "recorded": 81}, "/can_demo/obstacle/state/robot": {"lost": 0, "published": 81, "recorded": 81}, "/clock": {"lost": 0, "published": 81, "recorded": 81}, "/diagnostics": {"lost": 0, "published": 7, "recorded": 7}}'
  ros_distro: jazzy
