# Start or end of an episode, published by the simulator (or by whoever runs episodes on a real robot).

uint8 START=0
uint8 END=1

uint8 OUTCOME_NONE=0           # on START
uint8 OUTCOME_SUCCESS=1        # robot-ball distance fell below the threshold, both in bounds
uint8 OUTCOME_OUT_OF_BOUNDS=2  # robot or ball left the bounds
uint8 OUTCOME_TIMEOUT=3        # the time limit passed
uint8 OUTCOME_ABORTED=4        # a reset interrupted the episode

uint8 event
uint32 episode_id
# Who drives and what the episode is for:
#   train    the teacher demonstrates, the learner records it into its memory
#   critique the learner executes, the teacher critiques
#   test     the learner executes, no critique
#   teacher  the teacher executes for evaluation, nothing is recorded
string phase
lfd_msgs/InitialCondition initial_condition
uint8 outcome
builtin_interfaces/Time start_stamp  # stamp of the episode's first state
builtin_interfaces/Time end_stamp    # stamp of its last state; zero on START
uint32 steps                         # control steps executed; 0 on START
