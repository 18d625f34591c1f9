# One control step of the learner: what it observed, which datapoints it used, what it commanded.
# The trace that credit assignment (the critique update, paper Eq. 3) needs.

std_msgs/Header header          # stamp: the stamp of the inputs this step answers
uint32 episode_id               # 0 outside an episode
uint32 step                     # index of the step within the episode
uint32 memory_revision          # number of critiques applied to the memory when the step was taken
float64[6] observation          # phi, phi_dot, theta_dot, d, d_dot, dr_dot (paper section 5.1)
uint32[] datapoint              # per lookup group: index of the nearest datapoint in the memory
                                # (group after group, neighbours[g] of them for group g)
float64[] distance              # each datapoint's scaled distance D (paper Eq. 9)
geometry_msgs/Twist command     # the command sent (linear.x = v_cmd, angular.z = omega_cmd)
uint32[] neighbours             # per lookup group: how many datapoints it used; empty: one each
geometry_msgs/Twist desired     # the policy's command before the Table 1 limits
