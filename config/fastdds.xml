<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile that `thermal-mgmt run` (and its nodes) use unless FASTRTPS_DEFAULT_PROFILES_FILE
  is already set. Only discovery is changed: a participant announces itself 30 times, 100 ms apart
  (Fast DDS default: 5 times), before falling back to the 3 s lease announcements. With 9 processes
  starting at once on 2 cores the first 5 announcements are often missed, and the last nodes
  would be seen only at the next 3 s announcement (docs/performance.md has the start-up time).
  Transports and QoS stay as rmw_fastrtps sets them (ROS_AUTOMATIC_DISCOVERY_RANGE still applies).
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="thermal_mgmt_participant" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <initialAnnouncements>
            <count>30</count>
            <period><nanosec>100000000</nanosec></period>
          </initialAnnouncements>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
