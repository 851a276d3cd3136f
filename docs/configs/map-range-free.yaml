# The quick defaults with the distance sensor's free readings on the perceived map (docs/ablations.md,
# "The sensor's free cells"): the cells a move direction's measured free distance spans stay free
# whatever the depth frames say. Measured on the route planner and on one seed of static rho 1 and adaptive I.
nav: {map_range_free: true}
