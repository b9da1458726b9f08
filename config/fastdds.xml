<?xml version="1.0" encoding="UTF-8"?>
<!-- Fast DDS participant profile of the suite's node processes (core/dds.py selects it in
     every node executable unless the user set a profile of their own; under
     ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST it selects fastdds_localhost.xml instead).
     A process killed with SIGKILL cannot say goodbye: its participant, with its publishers, stays
     in every peer's graph until its lease runs out (20 s by default, measured here). Meanwhile the
     driver counts the dead guard's joint_command publisher next to the restarted one and refuses
     both as two commanders. A 3 s lease, announced every second by Fast DDS's own threads (not
     the Python executor), makes a restarted node usable ~3 s after the crash.
     UDP only, no shared memory: Fast DDS 2.14 loses a participant restarted after SIGKILL on
     shared memory (see fastdds_localhost.xml). -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>udp_only</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="orthoglide_participant" is_default_profile="true">
    <rtps>
      <userTransports><transport_id>udp_only</transport_id></userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
      <builtin>
        <discovery_config>
          <leaseDuration><sec>3</sec></leaseDuration>
          <leaseAnnouncement><sec>1</sec></leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
