<?xml version="1.0" encoding="UTF-8" ?>
<!--
  The suite's Fast DDS participant profile (vm_msgs_py.env sets FASTRTPS_DEFAULT_PROFILES_FILE to
  this file when it is unset). Only discovery timing: transports, peers and the discovery range stay
  what rmw_fastrtps makes of ROS_AUTOMATIC_DISCOVERY_RANGE (LOCALHOST here: nothing off loopback,
  checked with tcpdump on eth0).

  Why: a participant hears the ones created before it only at their next announcement. After its 5
  initial ones (0.5 s) Fast DDS announces every 3 s, so the nodes of a launch matched up to 3 s
  late, and a writer's publish stalls for up to 0.35 s while a reader matches: the stalls landed
  after the arms had started (a safety stop at start-up in about 1 run in 3). Announcing every
  0.1 s for the first 4 s covers the whole start-up of a launch; after that, Fast DDS's own 3 s
  (no cost while running). Measured here (the simulation, 12 s runs, bench/startup.py): the first
  motion 0.20-0.32 s after the KRC mock started and every stall before it, 0 stops in 4 runs.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="vm_participant" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <initialAnnouncements>
            <count>40</count>
            <period><sec>0</sec><nanosec>100000000</nanosec></period>
          </initialAnnouncements>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
