"""Energy profiles of the depth network (what the reward charges) and the local benchmark."""
