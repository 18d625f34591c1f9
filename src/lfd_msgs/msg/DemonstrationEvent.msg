# Start or stop of a demonstration a person marked (`teach demo start|stop`, the critique page),
# published by the learner on lfd/demonstration. The demonstration is the control steps stamped
# in [start_stamp, end_stamp), with the commands on cmd_vel (any Twist source: a teleop). Where
# episodes run (the simulator), a demonstration lies within one episode: one marked between
# episodes starts at the next episode's start, and an episode's end stops it.

uint8 START=0
uint8 STOP=1

uint8 event
uint32 demonstration_id              # its trajectory id in the memory
builtin_interfaces/Time start_stamp  # of its first step (the learner's clock, or an episode's start)
builtin_interfaces/Time end_stamp    # steps stamped before this are in it; zero on START
uint32 datapoints                    # on STOP: datapoints the learner added from it
string reason                        # on STOP: why it stopped ("stopped", "episode 7 ended", ...)
