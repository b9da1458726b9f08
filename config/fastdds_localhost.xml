<?xml version="1.0" encoding="UTF-8"?>
<!-- Fast DDS participant profile of the suite's node processes under
     ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST (core/dds.py switches to it): the rmw's own LOCALHOST
     set-up adds Fast DDS's shared-memory transport next to the profile's, and Fast DDS 2.14 loses
     a participant restarted after SIGKILL on it (it re-creates the dead participant's port
     segment, the peers keep writing into the old one: eProsima/Fast-DDS#5053, PR #4728).
     This is the same localhost-only discovery without shared memory: UDP, no multicast, the
     well-known ports of 32 participants on 127.0.0.1 as initial peers, and config/fastdds.xml's
     3 s lease. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>udp_localhost</transport_id>
      <type>UDPv4</type>
      <maxInitialPeersRange>32</maxInitialPeersRange>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="orthoglide_participant_localhost" is_default_profile="true">
    <rtps>
      <userTransports><transport_id>udp_localhost</transport_id></userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
      <builtin>
        <discovery_config>
          <leaseDuration><sec>3</sec></leaseDuration>
          <leaseAnnouncement><sec>1</sec></leaseAnnouncement>
        </discovery_config>
        <metatrafficUnicastLocatorList>
          <locator><udpv4/></locator>
        </metatrafficUnicastLocatorList>
        <initialPeersList>
          <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
        </initialPeersList>
      </builtin>
    </rtps>
  </participant>
</profiles>
