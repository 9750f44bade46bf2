<?xml version="1.0" encoding="UTF-8" ?>
<!-- The exo suite's Fast DDS profile across machines (see exo_msgs_py/dds.py): every participant
     takes discovery and user data on UDPv4 over the machine's interfaces. Under SUBNET it has no
     shared-memory transport at all (useBuiltinTransports false); under LOCALHOST with static
     peers rmw_fastrtps adds one itself, and the interface-less UDPv4 default locator keeps user
     data off it. Multicast discovery and ROS_STATIC_PEERS work as on Fast DDS's defaults. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>exo_udpv4</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="exo_udp_interfaces" is_default_profile="true">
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
      <userTransports>
        <transport_id>exo_udpv4</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
      <defaultUnicastLocatorList>
        <locator>
          <udpv4/>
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
