"""The formulations: each a set of hooks of the one engine (:mod:`varsph.engine.evaluation`)."""
