<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS profile that keeps all ROS 2 traffic of rcdpr_ros on the loopback interface.

  * One UDPv4 transport whose interface whitelist is 127.0.0.1; the builtin transports (UDPv4 on
    every interface, shared memory) are off, so nothing is sent on another interface.
  * Discovery is unicast only: every participant announces itself to 127.0.0.1 (initial peers on
    the well-known ports of participant ids 0..maxInitialPeersRange-1 of the domain) and listens for
    discovery on a 127.0.0.1 unicast locator. No multicast locator is configured.

  Use it with
      export FASTRTPS_DEFAULT_PROFILES_FILE=<share>/rcdpr_ros/config/dds/fastdds_localhost.xml
      export FASTDDS_DEFAULT_PROFILES_FILE=$FASTRTPS_DEFAULT_PROFILES_FILE
      export RMW_IMPLEMENTATION=rmw_fastrtps_cpp ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
  (`rcdpr sim` sets these itself unless --no-localhost is given.)
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>rcdpr_udp_loopback</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
      <!-- Initial announcements go to the ports of this many participant ids (default 4 is too few
           for the four nodes + tools + test probes of one domain). -->
      <maxInitialPeersRange>32</maxInitialPeersRange>
    </transport_descriptor>
  </transport_descriptors>

  <participant profile_name="rcdpr_localhost_participant" is_default_profile="true">
    <rtps>
      <useBuiltinTransports>false</useBuiltinTransports>
      <userTransports>
        <transport_id>rcdpr_udp_loopback</transport_id>
      </userTransports>
      <builtin>
        <metatrafficUnicastLocatorList>
          <locator>
            <udpv4>
              <address>127.0.0.1</address>
            </udpv4>
          </locator>
        </metatrafficUnicastLocatorList>
        <initialPeersList>
          <locator>
            <udpv4>
              <address>127.0.0.1</address>
            </udpv4>
          </locator>
        </initialPeersList>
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
</profiles>
