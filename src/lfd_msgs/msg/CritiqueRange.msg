# A chunk of an execution labelled by the teacher (paper section 4.2).

float64 BAD=0.0
float64 GOOD=1.0

float64 start  # s from the episode's start; the range is [start, end)
float64 end    # s from the episode's start
float64 g      # BAD or GOOD, the paper's binary label; a value in between grades the critique
string operator_name  # an advice operator for the range (lfd_learner/operators.py: lead_more, lead_less,
                  # turn_more, turn_less, faster, slower), on a bad range; "" none: Eq. 3 alone
float64 strength  # the operator's strength, in its range (e.g. lead_more: (0, 5])
