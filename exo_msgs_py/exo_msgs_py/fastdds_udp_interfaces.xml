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
