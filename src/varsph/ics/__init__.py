"""Initial conditions of heavy-ion collisions (SPEC_MILNE §8.1): entropy-density grids from a
Monte Carlo Glauber model (:mod:`varsph.ics.glauber`) or from TRENTo event files
(:mod:`varsph.ics.trento`), and their particles (:mod:`varsph.ics.grid`)."""
