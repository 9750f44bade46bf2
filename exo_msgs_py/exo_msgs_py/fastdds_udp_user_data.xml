<?xml version="1.0" encoding="UTF-8" ?>
<!-- The exo suite's default Fast DDS profile (see exo_msgs_py/dds.py): every participant
     receives user data on UDPv4 loopback instead of shared memory. Discovery is unchanged. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="exo_udp_user_data" is_default_profile="true">
    <rtps>
      <!-- A participant announces itself (SPDP) every 0.5 s instead of Fast DDS's 3 s. With
           the 3 s period, a writer in a freshly started process (a planner, a recorder)
           matched an already running subscriber 0.65-2.8 s later in 18 of 50 trials on this
           suite's 2-core test machine, quiet or busy, and a trajectory published in that
           window reached the joint_controller up to 2.1 s late, which it must reject as stale.
           With 0.5 s: every match within 0.21 s in 50 trials, every plan within 52 ms
           (benchmarks/bench_dds_discovery.py). -->
      <builtin>
        <discovery_config>
          <leaseAnnouncement>
            <sec>0</sec>
            <nanosec>500000000</nanosec>
          </leaseAnnouncement>
        </discovery_config>
      </builtin>
      <defaultUnicastLocatorList>
        <locator>
          <udpv4>
            <address>127.0.0.1</address>
          </udpv4>
        </locator>
      </defaultUnicastLocatorList>
    </rtps>
  </participant>
  <!-- A reliable writer repairs a lost sample only when its next heartbeat tells the reader
       what it missed; Fast DDS's default period is 3 s, so one datagram dropped by a full
       receive buffer (a busy or stopped subscriber) delayed a trajectory by 1.5-2.8 s.
       100 ms bounds that repair; heartbeats go only while samples are unacknowledged. -->
  <data_writer profile_name="exo_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>100000000</nanosec>
      </heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
