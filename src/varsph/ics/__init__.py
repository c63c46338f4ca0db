"""Initial conditions. Of heavy-ion collisions (SPEC_MILNE §8.1): entropy-density grids from a
Monte Carlo Glauber model (:mod:`varsph.ics.glauber`) or from TRENTo event files
(:mod:`varsph.ics.trento`), and their particles (:mod:`varsph.ics.grid`). Of the test
problems: periodic glasses relaxed with the production engine (:mod:`varsph.ics.glass`)."""
