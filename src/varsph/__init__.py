"""varsph: variational smoothed particle hydrodynamics.

The equations of motion follow from a discrete Lagrangian with a pluggable reference density
(volume weight), so momentum, angular momentum and energy are conserved by construction.
"""

# This file is the top of the layering (docs/architecture.md, "Module dependencies"); the
# version lives apart, in ``_version``, so that no module below has to import it from here.
# Importing any module of the package runs this file first, so ``config`` (which gives
# ``Simulation.config()`` the run configuration of a problem built from Python) is always
# loaded before user code runs.
from . import config, errors, problems  # noqa: F401
from ._version import __version__
from .io import load
from .simulation import Simulation

__all__ = ["Simulation", "load", "errors", "problems", "__version__"]
