<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS (the default ROS 2 Jazzy middleware) profile for stereo pairs above 512 KiB,
  such as KITTI's at its full 1241x376 (1.4 MB an image in colour, 0.47 MB in gray). Fast
  DDS's default shared-memory segment is 512 KiB: a larger pair falls back to UDP
  fragments, and with best-effort QoS most of them are lost (bench/node_latency.py: 40 of
  100 colour and 44 of 100 gray pairs reached vo_node on the 2-core development machine;
  93 and 99 with this profile). A 32 MiB segment carries them through shared memory whole. Give it to every process on the machine, the camera
  driver or bag player and vo_node alike:

    export FASTRTPS_DEFAULT_PROFILES_FILE=$(ros2 pkg prefix sganvo_ros)/share/sganvo_ros/config/fastdds_large_images.xml
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>shm_large</transport_id>
      <type>SHM</type>
      <segment_size>33554432</segment_size>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>udp</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="large_images" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>shm_large</transport_id>
        <transport_id>udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
