"""The learning data set from the primitive library (paper sec. IV, ref. [4]).

Input: the step length k [m] of each library entry (the only task parameter
here; the paper's ref. [4] allows more). Output: the entry's free OCP
parameters x (``library.data["x"]``, 72 numbers: base and swing-foot B-spline
control points [m, rad] and the load-sharing weight alpha of eq. (9)). They
are the parameters *after* the cyclic projection of
:class:`crunner_gym.primitives.step.StepParameterization`: the full control vector is
S x + k shift + const, so any prediction x(k) is a cyclic, impact-invariant
step (eq. (8), (12), (13) hold by construction) and only the optimality and
the inequality constraints (eq. (6), (7)) are left to the learning error.

Compression: the generators standardize x per parameter and keep the first
``n_components`` principal components; :func:`crunner_gym.primitives.generators.choose_n_components` takes the
fewest that explain at least its ``MIN_EXPLAINED`` of the standardized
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
:func:`crunner_gym.primitives.library.find_breaks` locates such jumps and the
generators fit one model per piece between them
(:meth:`crunner_gym.primitives.generators.Generator.fit`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PrimitiveDataset:
    """Step lengths k [m] (M,) and free parameters x (M, n_free) of a primitive library, with
    its branch breaks [m] and fingerprint (:class:`crunner_gym.primitives.library.PrimitiveLibrary`)."""

    step_length_m: np.ndarray
    x: np.ndarray
    breaks_m: np.ndarray
    fingerprint: str

    @classmethod
    def from_library(cls, library) -> "PrimitiveDataset":
        """From a :class:`crunner_gym.primitives.library.PrimitiveLibrary` (sorted by k)."""
        return cls(library.step_lengths, np.array(library.data["x"], dtype=float), library.breaks_m,
                   library.fingerprint)
