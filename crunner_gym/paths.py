"""Where the shipped configuration and data live: the one place the runtime finds them.

``PACKAGE_ROOT`` is the folder holding ``crunner_gym/``, ``configs/``, ``optimization/`` and
``learning/`` (the repository, or site-packages for a wheel). Every default data location below
is a path under it; the offline folders are read as data only (the runtime imports nothing from
them).
"""

from __future__ import annotations

from pathlib import Path

PACKAGE_ROOT = Path(__file__).resolve().parent.parent
CONFIG_DIR = PACKAGE_ROOT / "configs"                          # configs/*.yaml

OPTIMIZATION_DATA = PACKAGE_ROOT / "optimization" / "data"
PRIMITIVE_LIBRARY = OPTIMIZATION_DATA / "primitives.npz"        # the library over step length (one duration)
PRIMITIVE_LIBRARY_2D = OPTIMIZATION_DATA / "timing"             # the library over (k, ssp): ssp_*.npz

LEARNING_DATA = PACKAGE_ROOT / "learning" / "data"
GENERATORS = LEARNING_DATA                                      # <kind>/ : generators over k (gp, nn)
GENERATORS_2D = LEARNING_DATA / "timing"                        # <kind>/ : generators over (k, ssp) (linear, gp, nn)
HELDOUT = LEARNING_DATA / "heldout.npz"                         # held-out optima of PRIMITIVE_LIBRARY
HELDOUT_2D = LEARNING_DATA / "heldout_timing.npz"               # held-out optima of PRIMITIVE_LIBRARY_2D
POLICY = LEARNING_DATA / "residual"                             # the shipped residual policy
