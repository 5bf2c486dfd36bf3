<?xml version="1.0" encoding="UTF-8" ?>
<!-- pidoc_ros's Fast DDS defaults (ros/flow.py).
     Participant: it announces itself every 0.5 s and is given up 2 s after its last
     announcement rather than 20 s (Fast DDS's 3 s and 20 s): a reader killed with -9 holds
     a KEEP_ALL writer, and a lock-step simulator with it, until its participant is given
     up, so it is noticed within 2.5 s.
     Writers: a heartbeat every 100 ms rather than every 3 s, so that their readers
     acknowledge what they have, and ask again for what they could not take, within 100 ms.
     Readers: at most 100 samples held untaken rather than 5000: the executor takes each
     one before a timer or service that came after it, so under a flood a node's status and
     parameter services wait behind what its readers hold (5000 samples took seconds). A
     full reader stops acknowledging and so paces its writer (flow control, not loss). -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="pidoc_ros_participant" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <leaseDuration>
            <sec>2</sec>
            <nanosec>0</nanosec>
          </leaseDuration>
          <leaseAnnouncement>
            <sec>0</sec>
            <nanosec>500000000</nanosec>
          </leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
  <data_writer profile_name="pidoc_ros_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>100000000</nanosec>
      </heartbeatPeriod>
    </times>
  </data_writer>
  <data_reader profile_name="pidoc_ros_reader" is_default_profile="true">
    <topic>
      <resourceLimitsQos>
        <max_samples>100</max_samples>
        <max_samples_per_instance>100</max_samples_per_instance>
        <allocated_samples>100</allocated_samples>
      </resourceLimitsQos>
    </topic>
  </data_reader>
</profiles>
