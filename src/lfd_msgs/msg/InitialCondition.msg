# The world state an episode starts from (paper section 5.4). The robot starts at rest.
# Positions in the odom frame (m), velocities in m/s.

string set          # "train", "critiq" or "test" (I_train, I_critiq, I_test); empty when given explicitly
uint32 index        # index within the set
float64 ball_x
float64 ball_y
float64 ball_vx
float64 ball_vy
float64 robot_x
float64 robot_y
float64 robot_theta # rad, 0 faces +x
