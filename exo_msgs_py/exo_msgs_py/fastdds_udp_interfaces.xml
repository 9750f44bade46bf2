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
</profiles>
