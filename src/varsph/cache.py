"""The on-disk cache of artefacts that take seconds or minutes to build and depend only on
their parameters: the tabulated QCD EOS (:func:`varsph.physics.qcd_eos.qcd_eos`) and the glass
initial conditions (:func:`varsph.ics.glass.glass`).

The folder is ``$VARSPH_CACHE``, else ``$XDG_CACHE_HOME/varsph``, else ``~/.cache/varsph``.
A file is named by a digest of its parameters (:func:`digest`) and written atomically
(:func:`save_npz`: a temporary file in the same folder, then ``os.replace``), so that a reader
never sees half a file and two processes that build the same artefact at once both leave a
whole one.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any

import numpy as np


def cache_dir() -> Path:
    """The cache folder (not created here)."""
    root = os.environ.get("VARSPH_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "varsph")
    return Path(root)


def digest(key: dict[str, Any]) -> str:
    """16 hex digits of the SHA-256 of ``key`` as sorted JSON (its values must be JSON types)."""
    return hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:16]


def save_npz(path: Path, **arrays: Any) -> Path:
    """Write ``arrays`` to the ``.npz`` file ``path`` atomically (its folder is created) and
    return ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp.npz")
    try:
        np.savez(tmp, **arrays)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path
