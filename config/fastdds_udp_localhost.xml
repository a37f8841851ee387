<?xml version="1.0" encoding="UTF-8" ?>
<!--
  ptss_aftc's transport for localhost-only discovery: UDPv4 on the loopback interface
  only, no shared memory. Fast DDS 2.14's shared-memory transport sleeps 333 ms
  (SharedMemGlobal::Port::healthy_check) holding a lock the executor needs whenever a
  participant joins; rmw_fastrtps forces shared memory with
  ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, so ptss_aftc.ros.dds runs the package's
  processes with ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT and this file as
  FASTDDS_DEFAULT_PROFILES_FILE instead (docs/realtime.md, "The 0.33 s stalls"). Discovery as rmw does for LOCALHOST: unicast to 127.0.0.1, the ports of
  the first 32 participants of the domain, no multicast.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>ptss_udp_loopback</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
      <maxInitialPeersRange>32</maxInitialPeersRange>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="ptss_udp_loopback" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>ptss_udp_loopback</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
      <builtin>
        <metatrafficUnicastLocatorList>
          <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
        </metatrafficUnicastLocatorList>
        <initialPeersList>
          <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
        </initialPeersList>
      </builtin>
    </rtps>
  </participant>
</profiles>
