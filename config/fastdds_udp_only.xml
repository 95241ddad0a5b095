<?xml version="1.0" encoding="UTF-8"?>
<!-- Fast DDS profile for a graph split over several hosts (docs/reliability.md):
     UDPv4 only, no shared-memory transport (SHM would bypass the network between
     network namespaces / containers on one machine and cannot cross real hosts).
     Use with FASTRTPS_DEFAULT_PROFILES_FILE=<this file> (and RMW_FASTRTPS_USE_QOS_FROM_XML unset). -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>udp_only</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="udp_only_participant" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>udp_only</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
