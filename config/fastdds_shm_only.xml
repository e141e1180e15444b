<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Shared-memory-only Fast DDS profile: the default participant gets a single SHM
  transport and no builtin (UDP) transports, so no DDS traffic can leave the machine.
  Used by `make test`, the benchmarks and `make run`. On the robot, when a laptop must
  see the topics, unset FASTRTPS_DEFAULT_PROFILES_FILE to get the normal UDP transports.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>ebert_shm</transport_id>
        <type>SHM</type>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="ebert_shm_only" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>ebert_shm</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
