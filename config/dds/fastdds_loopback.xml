<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Loopback-only Fast DDS profile of the exoskeleton graph (Fast DDS 2.14, rmw_fastrtps_cpp).
  Loaded through FASTRTPS_DEFAULT_PROFILES_FILE (Fast DDS 2.14 ignores the FASTDDS_ name)
  together with ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT: see loopback.env.

  Why each piece is here:
  - useBuiltinTransports false: the builtin UDPv4 transport binds 0.0.0.0 and joins the
    discovery multicast group on every interface.
  - SHM transport: same-host data goes through shared memory (no socket at all).
  - UDPv4 restricted to 127.0.0.1 by interfaceWhiteList; maxInitialPeersRange 32 so that
    the unicast discovery to 127.0.0.1 reaches participants beyond the first few (without
    it, a pair of nodes started after five other processes heard nothing).
  - metatraffic unicast locator and the initial peer 127.0.0.1, and an empty multicast
    locator list: discovery is unicast on loopback only. No default unicast locator is
    set, so user data gets one locator per user transport: shared memory between the
    nodes of this machine, UDPv4 on 127.0.0.1 only as the fallback (listing only a UDPv4
    default locator sent every sample through a socket).
  With ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET the rmw would add a multicast peer, and at
  LOCALHOST it adds its own unrestricted UDPv4 transport; SYSTEM_DEFAULT leaves this
  profile alone. To deploy across machines use network.env instead (README).
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>exo_shm</transport_id>
        <type>SHM</type>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>exo_udp_loopback</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
        <maxInitialPeersRange>32</maxInitialPeersRange>
      </transport_descriptor>
    </transport_descriptors>

    <participant profile_name="exo_loopback_participant" is_default_profile="true">
      <rtps>
        <useBuiltinTransports>false</useBuiltinTransports>
        <userTransports>
          <transport_id>exo_shm</transport_id>
          <transport_id>exo_udp_loopback</transport_id>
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
      </rtps>
    </participant>
  </profiles>
</dds>
