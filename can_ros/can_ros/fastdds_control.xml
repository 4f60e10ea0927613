<?xml version="1.0" encoding="UTF-8" ?>
<!--
  The Fast DDS profile of the CAN stack's nodes (can_ros.dds_profile): every DataWriter of the
  process sends its periodic heartbeat every 50 ms instead of Fast DDS's default 3 s.

  Why: a reliable sample lost on its way (a reader's process held up while a flood of
  messages filled its receive queue) is sent again only after the writer's next heartbeat, and
  a reliable reader delivers nothing after a gap until the gap is repaired. A module held up
  0.6 s (30 steps at 50 Hz) under a 2 kHz flood of its upstream topic fell back for a median of
  62 steps beyond the hold-up's own with 3 s, 9 with 50 ms
  (can_bringup/benchmarks/bench_flood.py, its hold-up runs; README).
  A heartbeat goes out only while a writer has samples not yet acknowledged.

  Everything else stays at the middleware's defaults; the QoS a node asks for (reliability,
  history, depth, durability) is rmw_fastrtps's as usual. Use it for your own processes with
  export FASTRTPS_DEFAULT_PROFILES_FILE=<this file>; a file you set yourself replaces it.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="can_control_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>50000000</nanosec>
      </heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
