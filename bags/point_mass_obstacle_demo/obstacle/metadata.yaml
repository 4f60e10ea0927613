rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 641292035
  starting_time:
    nanoseconds_since_epoch: 1797123985388232261
  message_count: 272
  topics_with_message_count:
    - topic_metadata:
        name: /can_demo/obstacle/action
        type: can_msgs/msg/Action
        serialization_format: cdr
        offered_qos_profiles: []
        type_description_hash: RIHS01_b1846759d5ef407f747a29c13206f4468305ca5f920e4e5d12a22af2b4bc2919
      message_count: 54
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
        type_description_hash: RIHS01_913e79d4e9365b7fc563a010c28f1940591779db9ee6b98d64beeb11d9fd476b
      message_count: 54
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
        type_description_hash: RIHS01_7c67fa10f501a0689d2df15edebf62220201750b44914c363e3e3aab295d283e
      message_count: 55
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
        type_description_hash: RIHS01_3fa887434c22be4153a4df560bfe5f22fc641a8cc18cbef674faf35f8649d4bb
      message_count: 55
    - topic_metadata:
        name: /can_demo/obstacle/reach/action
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
        type_description_hash: RIHS01_b1846759d5ef407f747a29c13206f4468305ca5f920e4e5d12a22af2b4bc2919
      message_count: 54
  compression_format: ''
  compression_mode: ''
  relative_file_paths:
    - obstacle_0.mcap
  files:
    - path: obstacle_0.mcap
      starting_time:
        nanoseconds_since_epoch: 1797123985388232261
      duration:
        nanoseconds: 641292035
      message_count: 272
  custom_data:
    recorder.recorded: '272'
    recorder.published: '272'
    recorder.lost: '0'
    recorder.topics: '{"/can_demo/obstacle/action": {"lost": 0, "published": 54, "recorded": 54}, "/can_demo/obstacle/reach/action": {"lost": 0, "published": 54, "recorded": 54}, "/can_demo/obstacle/reward": {"lost": 0, "published": 54, "recorded": 54}, "/can_demo/obstacle/state/obstacle_0": {"lost": 0, "published": 55, "recorded": 55}, "/can_demo/obstacle/state/robot": {"lost": 0, "published": 55, "recorded": 55}}'
  ros_distro: jazzy
