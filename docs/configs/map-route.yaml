# The navigator with memory (docs/ablations.md, "map-route.yaml"): the perceived map, the blocked moves
# masked, the route on the map in the observation, the route as the warm start's expert, the lower RL
# learning rate, validation on 1,000 paths by success. Train with --timesteps 100000 --threads 1.
nav: {map_in_obs: true, mask_blocked_moves: true, map_plan_in_obs: true, map_range_sensor: true}
warm_start: {expert: route, demo_paths: 1500, dagger_rounds: 2, dagger_paths: 1000}
dqn: {learning_rate: 0.0001}
validation: {val_paths: 1000, select: success}
