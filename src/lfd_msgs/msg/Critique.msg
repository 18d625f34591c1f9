# A critique as it was applied to the learner's memory, published by the critic.

std_msgs/Header header            # when it was applied
uint32 episode_id
string source                     # who critiqued, e.g. "human" or "auto"
lfd_msgs/CritiqueRange[] ranges   # as requested
uint32[] steps                    # the episode's steps the ranges cover
float64[] g                       # the label of each of those steps
string[] operator_name            # the operator of each of those steps ("" none); empty: none
float64[] strength                # its strength
uint32 memory_revision            # memory revision after the update
uint32 datapoints_updated         # (datapoint, group) pairs whose m changed
uint32 datapoints_advised         # (datapoint, kind) pairs whose advice an operator set
