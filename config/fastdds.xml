<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS profile of the graph's nodes (lfd_learner/nodes.py init(): used where
  FASTRTPS_DEFAULT_PROFILES_FILE is not set; add this profile to a file of your own).

  rmw_fastrtps sends a service's response only once the response writer has matched the
  client's response reader, and waits for that match for the writer's max_blocking_time,
  100 ms by default; after that it drops the response ("client will not receive response").
  A client that has just appeared is discovered in two announcements, its request writer and
  its response reader; on a busy machine the second one may come later than 100 ms after the
  request, and the call is never answered. Here the response waits up to 2 s. The node's
  callbacks wait as long only for a client whose reader never matches (an incompatible QoS);
  a real base's own command timeout stops it within that.

  "service" is the profile rmw_fastrtps takes for every service's and client's writer.

  "topic" is the default for every other writer. After a writer sends a sample to a reliable
  reader in another process, Fast DDS ignores that reader's negative acknowledgements of it for
  nackSupressionDuration (the sample is still on its way); the timer that ends this is started
  at every send when it is not running. Its default, 0, wakes Fast DDS's event thread at every
  message of every such reader, to look through all the samples kept for it: about three
  wake-ups a message (test/test_fastdds_profile.py counts them), CPU that the lockstep graph's
  other threads wait for. At 4 ms the timer runs at most 250 times a second per reader: a tenth
  of the wake-ups.
  A reader answers a heartbeat after its heartbeatResponseDelay (5 ms by default), so a negative
  acknowledgement that follows a loss arrives more than 4 ms after the send: none is ignored.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <data_writer profile_name="service">
      <qos>
        <reliability>
          <max_blocking_time><sec>2</sec></max_blocking_time>
        </reliability>
      </qos>
    </data_writer>
    <data_writer profile_name="topic" is_default_profile="true">
      <times>
        <nackSupressionDuration><sec>0</sec><nanosec>4000000</nanosec></nackSupressionDuration>
      </times>
    </data_writer>
  </profiles>
</dds>
