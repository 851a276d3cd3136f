# The memoryless policy (docs/ablations.md, first row): three depth frames and the quick vector, no map,
# A*'s labels, 300,000 RL steps at the learning rate 3e-4, 200 validation paths by return.
nav: {map_in_obs: false, mask_blocked_moves: false, map_plan_in_obs: false, map_range_sensor: false, map_occupancy: sticky}
warm_start: {expert: planner, demo_paths: 6000, dagger_rounds: 3, dagger_paths: 2000}
dqn: {learning_rate: 0.0003, total_timesteps: 300000}
validation: {val_paths: 200, select: return}
