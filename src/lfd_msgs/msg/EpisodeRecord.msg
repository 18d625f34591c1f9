# One complete episode as the critic recorded it from the topics, published on lfd/episode_record
# (the episodes of the critic's publish_phases) once it is complete: its END came, and in the
# phases the learner drives, all its decisions (or the critic's decision_wait passed).
# /critic/get_episode answers the same, with the labels.

lfd_msgs/EpisodeEvent episode      # its END
nav_msgs/Path robot_path           # one pose per step, odom frame
nav_msgs/Path ball_path
lfd_msgs/Decision[] decisions      # empty for episodes the learner did not drive
