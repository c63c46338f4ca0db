"""The package version, in a module of its own.

Every module that needs the version imports it from here (``from ._version import
__version__``), never from the package itself: ``varsph/__init__.py`` imports the simulation
layers, so a module below it that read ``varsph.__version__`` would close an import cycle.
Keep it equal to ``version`` in ``pyproject.toml``.
"""

__version__ = "0.1.0"
