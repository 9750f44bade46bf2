<?xml version="1.0" encoding="UTF-8" ?>
<!-- The exo suite's default Fast DDS profile (see exo_msgs_py/dds.py): every participant
     receives user data on UDPv4 loopback instead of shared memory. Discovery is unchanged. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="exo_udp_user_data" is_default_profile="true">
    <rtps>
      <!-- A participant announces itself (SPDP) every 0.5 s instead of Fast DDS's 3 s. A writer
           in a freshly started process (a planner, a recorder) is matched with a running
           subscriber within about one announcement period, and a trajectory published before
           the match arrives with it: with the 3 s period, 21 of 78 plans published 0.3-0.8 s
           after the writer's creation reached the subscriber more than 0.5 s late (up to
           2.8 s), which the joint_controller must reject as stale; with 0.5 s, none (the
           slowest 0.33 s). 2-core test machine, quiet and busy;
           benchmarks/bench_dds_discovery.py. -->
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
