"""The learner of Argall, Browning and Veloso (HRI 2007): 1-NN over a critique-scaled memory."""
