<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS profile for large images (edgestereo_ros).

  Fast DDS's default shared-memory segment (512 KB) cannot hold a 640x480 rgb8 frame
  (921,600 bytes), so same-host samples fall back to fragmented UDP and a best-effort
  subscriber loses frames. This profile gives every participant a 64 MB shared-memory
  segment (room for dozens of such frames) and keeps UDPv4 for other hosts and discovery.

  Turn it on for every process of the stack (camera driver, node, viewers, ros2 bag):
    export FASTRTPS_DEFAULT_PROFILES_FILE=<share>/edgestereo_ros/config/fastdds_large_images.xml
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>edgestereo_shm_64mb</transport_id>
      <type>SHM</type>
      <segment_size>67108864</segment_size>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>edgestereo_udpv4</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>

  <participant profile_name="edgestereo_large_images" is_default_profile="true">
    <rtps>
      <useBuiltinTransports>false</useBuiltinTransports>
      <userTransports>
        <transport_id>edgestereo_shm_64mb</transport_id>
        <transport_id>edgestereo_udpv4</transport_id>
      </userTransports>
    </rtps>
  </participant>
</profiles>
