<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS profile for the APF quadrotor graph on one machine (docs/design.md §7).
  Fresh processes otherwise need about 3 s to discover each other; frequent initial
  announcements and a short lease make matching take well under a second.
  Loaded through FASTRTPS_DEFAULT_PROFILES_FILE by scripts/launch.py and the tests.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="apf_quadrotor_participant" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <leaseDuration>
            <sec>5</sec>
          </leaseDuration>
          <leaseAnnouncement>
            <sec>0</sec>
            <nanosec>250000000</nanosec>
          </leaseAnnouncement>
          <initialAnnouncements>
            <count>10</count>
            <period>
              <sec>0</sec>
              <nanosec>100000000</nanosec>
            </period>
          </initialAnnouncements>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
