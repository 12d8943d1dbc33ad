<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS participant defaults for the experiment's graph (scripts/ros_env.sh points
  FASTRTPS_DEFAULT_PROFILES_FILE here unless the caller chose a file). Only the timing of
  participant discovery differs from Fast DDS's defaults: a participant announces itself
  10 times at 0.1 s after it starts (default 5) and then every 0.5 s (default 3 s), so a
  node whose first announcements were missed is found within 0.5 s instead of ~3 s
  (the start-up waited 2.5-3.5 s on that). Lease duration (20 s), transports and
  ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST are untouched.
-->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <participant profile_name="ilc_motion_participant" is_default_profile="true">
      <rtps>
        <builtin>
          <discovery_config>
            <initialAnnouncements>
              <count>10</count>
              <period><sec>0</sec><nanosec>100000000</nanosec></period>
            </initialAnnouncements>
            <leaseAnnouncement><sec>0</sec><nanosec>500000000</nanosec></leaseAnnouncement>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>
  </profiles>
</dds>
