"""The learning data set from the primitive library (paper sec. IV, ref. [4]).

Input: the step length k [m] of each library entry (the only task parameter
here; the paper's ref. [4] allows more). Output: the entry's free OCP
parameters x (``library.data["x"]``, 72 numbers: base and swing-foot B-spline
control points [m, rad] and the load-sharing weight alpha of eq. (9)). They
are the parameters *after* the cyclic projection of
:class:`optimization.step.StepParameterization`: the full control vector is
S x + k shift + const, so any prediction x(k) is a cyclic, impact-invariant
step (eq. (8), (12), (13) hold by construction) and only the optimality and
the inequality constraints (eq. (6), (7)) are left to the learning error.

Compression: the generators standardize x per parameter and keep the first
``n_components`` principal components; :func:`choose_n_components` takes the
fewest that explain at least :data:`MIN_EXPLAINED` of the standardized
variance. The threshold is set by what truncation does to the primitives, not
to the variance: reconstructing every library entry from n components and
re-checking it on the OCP's fine grid (eq. (5) cost, constraints relative to
their limits as in :func:`learning.evaluation.violation_fractions`) gave, on
the shipped library (21 entries, k = 0 ... 0.45 m, so at most 20 components),

====  ===================  ====================  ======================
n     residual variance    worst cost change     worst violation
====  ===================  ====================  ======================
13    3.4e-5               +0.52 %               4.2 % of a limit
16    3.0e-6               +0.18 %               2.0 %
19    1.5e-7               +0.12 %               0.8 %
20    0                    0                     0
====  ===================  ====================  ======================

The motor torque of eq. (10) contains the fourth derivative of the joint
trajectories, so small parameter errors cost much; 1 - 1e-9 keeps all 20
components here: the PCA decorrelates the outputs but drops nothing.

Branches: the optima are not smooth functions of k. Where a constraint becomes
active they bend, and between k = 0.3375 and 0.34375 m they jump to another
branch: the ascending and the descending continuation of ``crunner optimize``
both land on one branch below and another above, and two rounds of
``--refine-breaks`` narrowed the jump from 0.325 - 0.35 m to that
interval (the standardized parameter change across it is 18 times the median
neighbour change). A regressor through a jump mixes two gaits that are each
feasible into one that is not (linear interpolation across the jump violates
a contact row of eq. (6) by 29 % at its midpoint, ``crunner learn --evaluate``).
:func:`optimization.library.find_breaks` locates such jumps and the
generators fit one model per piece between them
(:meth:`learning.generators.Generator.fit`).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np

from learning.generators import explained_variance_ratio
from optimization.library import find_breaks

MIN_EXPLAINED = 1.0 - 1e-9     # fraction of the standardized parameter variance kept by the PCA


@dataclass(frozen=True)
class PrimitiveDataset:
    """Step lengths k [m] (M,) and free parameters x (M, n_free) of a primitive library."""

    step_length_m: np.ndarray
    x: np.ndarray

    @classmethod
    def from_library(cls, library) -> "PrimitiveDataset":
        """From an :class:`optimization.primitive.PrimitiveLibrary` (sorted by k)."""
        return cls(library.step_lengths, np.array(library.data["x"], dtype=float))

    @property
    def breaks_m(self) -> np.ndarray:
        """Where the optima change branch (:func:`find_breaks`) [m]."""
        return find_breaks(self.step_length_m, self.x)

    @property
    def fingerprint(self) -> str:
        """A short hash of k and x: ties trained models and held-out caches to this library."""
        h = hashlib.sha256(np.ascontiguousarray(self.step_length_m, dtype=float).tobytes())
        h.update(np.ascontiguousarray(self.x, dtype=float).tobytes())
        return h.hexdigest()[:16]


def choose_n_components(x: np.ndarray, min_explained: float = MIN_EXPLAINED) -> int:
    """The fewest principal components explaining ``min_explained`` of the standardized variance."""
    ratio = explained_variance_ratio(x)
    return int(min(np.searchsorted(np.cumsum(ratio), min_explained - 1e-15) + 1, len(ratio)))
