# The quick defaults trained far past their 100,000 RL steps to see where validation flattens
# (docs/ablations.md, "How long to train"): the same exploration schedule (30,000 steps, absolute),
# validation every 4,000 episodes (about 110,000 steps) on the same 1,000 paths, no early stop, a
# checkpoint every 250,000 steps. Run with --timesteps 3000000.
validation: {val_every_episodes: 4000, patience: 1000}
dqn: {checkpoint_steps: 250000}
