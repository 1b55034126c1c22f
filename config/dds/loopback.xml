<?xml version="1.0" encoding="UTF-8" ?>
<!--
  quadftc_ros: Fast DDS (2.14, Jazzy's rmw_fastrtps_cpp) bound to the loopback interface.

  Applied through FASTRTPS_DEFAULT_PROFILES_FILE (the name Fast DDS 2.x reads) whenever
  discovery is loopback-only (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, the project's
  default) and the user has not named a profiles file of their own; the range is then handed
  to this profile (SYSTEM_DEFAULT). See quadftc_ros/nodes/dds_profile.py, docs/security.md.

  Without it, Fast DDS binds its UDP sockets on 0.0.0.0 and opens senders on every
  non-loopback interface even with loopback discovery. Here the only transports are shared
  memory (same-host delivery: the fast path between the graph's processes, unchanged) and
  UDPv4 restricted to 127.0.0.1 (discovery, and whatever does not go through shared memory).
  Participant QoS only: RMW_FASTRTPS_USE_QOS_FROM_XML is not needed (it is about the QoS of
  publishers and subscriptions, which stay the nodes' own).
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
    <transport_descriptors>
        <transport_descriptor>
            <transport_id>quadftc_loopback_udpv4</transport_id>
            <type>UDPv4</type>
            <!-- Discovery is by unicast to the 127.0.0.1 ports of participant ids 0..31 of the
                 domain (no multicast): Fast DDS's default of 4 left the 5th and later
                 processes of a graph unaware of one another. -->
            <maxInitialPeersRange>32</maxInitialPeersRange>
            <!-- Fast DDS 2.14's allowlist; interfaceWhiteList still parses but is deprecated. -->
            <interfaces>
                <allowlist>
                    <interface name="127.0.0.1" netmask_filter="OFF"/>
                </allowlist>
            </interfaces>
        </transport_descriptor>
        <transport_descriptor>
            <transport_id>quadftc_shm</transport_id>
            <type>SHM</type>
        </transport_descriptor>
    </transport_descriptors>

    <participant profile_name="quadftc_loopback" is_default_profile="true">
        <rtps>
            <useBuiltinTransports>false</useBuiltinTransports>
            <userTransports>
                <transport_id>quadftc_shm</transport_id>
                <transport_id>quadftc_loopback_udpv4</transport_id>
            </userTransports>
            <builtin>
                <!-- Where discovery announcements go: this host only. -->
                <initialPeersList>
                    <locator>
                        <udpv4>
                            <address>127.0.0.1</address>
                        </udpv4>
                    </locator>
                </initialPeersList>
                <!-- Where this participant listens for them (no multicast listener). -->
                <!-- No defaultUnicastLocatorList: given one, Fast DDS announces only those
                     locators for user data, so shared memory went unused and every sample
                     took UDP (lost under load, a lockstep run no longer bit-identical).
                     Left to the transports, user data gets shared memory plus UDP on the
                     allowlisted 127.0.0.1. -->
                <metatrafficUnicastLocatorList>
                    <locator>
                        <udpv4>
                            <address>127.0.0.1</address>
                        </udpv4>
                    </locator>
                </metatrafficUnicastLocatorList>
            </builtin>
        </rtps>
    </participant>
</profiles>
