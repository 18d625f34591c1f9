# An execution the learner approved into its memory (lfd_msgs/srv/Approve), published on
# lfd/approval so that a recording can rebuild the memory.

std_msgs/Header header   # when it was approved
uint32 episode_id
string source
uint32 datapoints        # added
uint32 memory_revision   # the memory's revision when it was added
