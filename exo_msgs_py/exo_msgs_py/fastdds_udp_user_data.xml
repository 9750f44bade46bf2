<?xml version="1.0" encoding="UTF-8" ?>
<!-- The exo suite's default Fast DDS profile (see exo_msgs_py/dds.py): every participant
     receives user data on UDPv4 loopback instead of shared memory. Discovery is unchanged. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="exo_udp_user_data" is_default_profile="true">
    <rtps>
      <defaultUnicastLocatorList>
        <locator>
          <udpv4>
            <address>127.0.0.1</address>
          </udpv4>
        </locator>
      </defaultUnicastLocatorList>
    </rtps>
  </participant>
</profiles>
