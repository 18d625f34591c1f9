# A chunk of an execution labelled by the teacher (paper section 4.2).

float64 BAD=0.0
float64 GOOD=1.0

float64 start  # s from the episode's start; the range is [start, end)
float64 end    # s from the episode's start
float64 g      # BAD or GOOD, the paper's binary label; a value in between grades the critique
