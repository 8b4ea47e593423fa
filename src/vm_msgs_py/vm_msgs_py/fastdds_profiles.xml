<?xml version="1.0" encoding="UTF-8" ?>
<!--
  The suite's Fast DDS participant profile (vm_msgs_py.env sets FASTRTPS_DEFAULT_PROFILES_FILE to
  this file when it is unset). Only discovery timing: transports, peers and the discovery range stay
  what rmw_fastrtps makes of ROS_AUTOMATIC_DISCOVERY_RANGE (LOCALHOST here: nothing off loopback,
  checked with tcpdump on eth0).

  Why: a participant hears the ones created before it only at their next periodic announcement
  (Fast DDS default every 3 s); the matches then come late, and a writer's publish stalls for up to
  0.35 s while a reader matches. Measured here (the simulation scenario, 12 s, the controller's
  first motion after the KRC mock started): default 2.6-3.1 s, with stalls of 0.3 s landing in the
  motion (safety stops in about 1 run in 3); every 0.25 s: 0.2-0.9 s, the stalls (at most 0.13 s)
  before the motion, 0 stops in 6 runs.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="vm_participant" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <leaseAnnouncement><sec>0</sec><nanosec>250000000</nanosec></leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
