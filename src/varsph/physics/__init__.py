"""The physics, scalar and loop-free: the variational pair function, dissipation, reference
weights, equations of state, primitive recovery."""
