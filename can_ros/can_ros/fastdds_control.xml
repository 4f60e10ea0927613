<?xml version="1.0" encoding="UTF-8" ?>
<!--
  The Fast DDS profile of the CAN stack's nodes (can_ros.dds_profile): every DataWriter of the
  process sends its periodic heartbeat every 50 ms instead of Fast DDS's default 3 s.

  Why: a reliable sample lost on its way (a reader's process held up while a flood of
  messages filled its receive queue) is sent again only after the writer's next heartbeat, and
  a reliable reader delivers nothing after a gap until the gap is repaired. With 3 s, a module
  held up 0.6 s under a 2 kHz flood of its upstream topic fell back for ~80 steps at 50 Hz, the
  hold-up's own 30 and ~1 s of repair after it; with 50 ms, 35 (tests/test_flood.py).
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
