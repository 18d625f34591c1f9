# The learner's memory M as it is now; published (transient local) whenever it changes.

std_msgs/Header header
string lookup               # grouped (the paper's two lookups) or joint
uint32 datapoints
uint32 trajectories         # demonstrations in M
uint32 last_trajectory      # episode id of the demonstration added last (0: none)
uint32 revision             # critiques applied
string file                 # where M is saved
