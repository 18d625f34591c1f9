"""The teacher's critique (Argall, Browning and Veloso, HRI 2007, sections 4.2 and 6.2-6.4):
executions as the critic recorded them, time ranges flagged good or bad, applied to the learner."""
