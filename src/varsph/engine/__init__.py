"""The engine: kernels, geometry, the sorted frame and its passes, neighbour search, the H
solve, and the one evaluation with the formulation contract (:mod:`varsph.engine.evaluation`).
It knows no physics."""
