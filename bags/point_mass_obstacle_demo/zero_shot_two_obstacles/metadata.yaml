rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 2320000000
  starting_time:
    nanoseconds_since_epoch: 0
  message_count: 1411
  topics_with_message_count:
    - topic_metadata:
        name: /clock
        type: rosgraph_msgs/msg/Clock
        serialization_format: cdr
        offered_qos_profiles: []
        type_description_hash: RIHS01_692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564
      message_count: 117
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
      message_count: 11
    - topic_metadata:
        name: /can_demo/zero_shot_two_obstacles/obstacle_1/action
        type: can_msgs/msg/Action
        serialization_format: cdr
        offered_qos_profiles: []
        type_description_hash: RIHS01_fd59fcaac59a89b27060bda55beccc7d03a0128c814089d879c58c9ad7db5c92
      message_count: 116
    - topic_metadata:
        name: /can_demo/zero_shot_two_obstacles/reward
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
      message_count: 116
    - topic_metadata:
        name: /can_demo/zero_shot_two_obstacles/scene/end_effector_pose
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
      message_count: 117
    - topic_metadata:
        name: /can_demo/zero_shot_two_obstacles/scene/end_effector_tf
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
      message_count: 117
    - topic_metadata:
        name: /can_demo/zero_shot_two_obstacles/scene/joint_states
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
      message_count: 117
    - topic_metadata:
        name: /can_demo/zero_shot_two_obstacles/scene/markers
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
      message_count: 117
    - topic_metadata:
        name: /can_demo/zero_shot_two_obstacles/state/obstacle_0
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
      message_count: 117
    - topic_metadata:
        name: /can_demo/zero_shot_two_obstacles/state/obstacle_1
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
      message_count: 117
    - topic_metadata:
        name: /can_demo/zero_shot_two_obstacles/state/robot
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
      message_count: 117
    - topic_metadata:
        name: /can_demo/zero_shot_two_obstacles/base/action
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
      message_count: 116
    - topic_metadata:
        name: /can_demo/zero_shot_two_obstacles/obstacle_0/action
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
      message_count: 116
  compression_format: ''
  compression_mode: ''
  relative_file_paths:
    - zero_shot_two_obstacles_0.mcap
  files:
    - path: zero_shot_two_obstacles_0.mcap
      starting_time:
        nanoseconds_since_epoch: 0
      duration:
        nanoseconds: 2320000000
      message_count: 1411
  custom_data:
    recorder.recorded: '1411'
    recorder.published: '1411'
    recorder.lost: '0'
    recorder.topics: '{"/can_demo/zero_shot_two_obstacles/base/action": {"lost": 0, "published": 116, "recorded": 116}, "/can_demo/zero_shot_two_obstacles/obstacle_0/action": {"lost": 0, "published": 116, "recorded": 116}, "/can_demo/zero_shot_two_obstacles/obstacle_1/action": {"lost": 0, "published": 116, "recorded": 116}, "/can_demo/zero_shot_two_obstacles/reward": {"lost": 0, "published": 116, "recorded": 116}, "/can_demo/zero_shot_two_obstacles/scene/end_effector_pose": {"lost": 0, "published": 117, "recorded": 117}, "/can_demo/zero_shot_two_obstacles/scene/end_effector_tf": {"lost": 0, "published": 117, "recorded": 117}, "/can_demo/zero_shot_two_obstacles/scene/joint_states": {"lost": 0, "published": 117, "recorded": 117}, "/can_demo/zero_shot_two_obstacles/scene/markers": {"lost": 0, "published": 117, "recorded": 117}, "/can_demo/zero_shot_two_obstacles/state/obstacle_0": {"lost": 0, "published": 117, "recorded": 117}, "/can_demo/zero_shot_two_obstacles/state/obstacle_1": {"lost": 0, "published": 117, "recorded": 117}, "/can_demo/zero_shot_two_obstacles/state/robot": {"lost": 0, "published": 117, "recorded": 117}, "/clock": {"lost": 0, "published": 117, "recorded": 117}, "/diagnostics": {"lost": 0, "published": 11, "recorded": 11}}'
  ros_distro: jazzy
