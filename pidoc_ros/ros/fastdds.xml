<?xml version="1.0" encoding="UTF-8" ?>
<!-- pidoc_ros's Fast DDS defaults (ros/flow.py): every data writer sends a heartbeat every
     100 ms rather than every 3 s, so that its readers acknowledge what they have, and ask
     again for what they could not take, within 100 ms. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="pidoc_ros_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>100000000</nanosec>
      </heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
