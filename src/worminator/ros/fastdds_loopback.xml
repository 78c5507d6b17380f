<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile that keeps all DDS traffic on the loopback interface.

  Used by the test-suite (tests/ros/conftest.py) and by `worminator ros2 ... -\-loopback`.
  Point FASTDDS_DEFAULT_PROFILES_FILE at this file (worminator.ros.loopback does it).

  * one UDPv4 transport, allowed only on 127.0.0.1; no shared-memory or built-in transports
  * discovery by unicast to 127.0.0.1 only: no multicast locators, 127.0.0.1 as the only
    initial peer; maxInitialPeersRange 32 so up to 32 participants on this host find each
    other (Fast DDS probes one port per participant id)
  * fast initial announcements, so processes started together discover each other in well
    under a second
-->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>worminator_udp_loopback</transport_id>
        <type>UDPv4</type>
        <maxInitialPeersRange>32</maxInitialPeersRange>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
      </transport_descriptor>
    </transport_descriptors>

    <participant profile_name="worminator_loopback" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>worminator_udp_loopback</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
        <defaultUnicastLocatorList>
          <locator>
            <udpv4>
              <address>127.0.0.1</address>
            </udpv4>
          </locator>
        </defaultUnicastLocatorList>
        <builtin>
          <discovery_config>
            <!-- announce fast for 3 s so processes started together find each other quickly -->
            <initialAnnouncements>
              <count>30</count>
              <period>
                <nanosec>100000000</nanosec>
              </period>
            </initialAnnouncements>
            <leaseAnnouncement>
              <sec>1</sec>
            </leaseAnnouncement>
            <leaseDuration>
              <sec>10</sec>
            </leaseDuration>
          </discovery_config>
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
