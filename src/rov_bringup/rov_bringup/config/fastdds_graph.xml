<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS defaults for the project's graphs (rov_bringup.rosenv.graph_env sets
     FASTRTPS_DEFAULT_PROFILES_FILE to this file unless one is set already).
     Why each value, measured on the project's 2-core machine (docs/architecture.md,
     "Graph start-up"):
     * leaseAnnouncement 0.25 s (Fast DDS default 3 s) and 20 initial announcements
       every 50 ms (default 5 every 100 ms): a participant that missed another's
       initial announcements found it only at the next 3 s announcement; the
       publishers of a 0.1 s run were matched 2.7 s after the nodes were up, 0.1 s
       with these values. The lease itself stays 20 s (the default).
     * heartbeatPeriod 50 ms (default 3 s) for every writer: a reliable writer's
       wait_for_all_acked (the simulator's flush at exit) and the repair of a lost
       sample both wait for a heartbeat; the flush took ~1.8 s, ~0.05 s with it. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="rov_graph_participant" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <leaseAnnouncement><sec>0</sec><nanosec>250000000</nanosec></leaseAnnouncement>
          <initialAnnouncements>
            <count>20</count>
            <period><sec>0</sec><nanosec>50000000</nanosec></period>
          </initialAnnouncements>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
  <data_writer profile_name="rov_graph_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>50000000</nanosec></heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
