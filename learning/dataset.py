"""The learning data set from a primitive library over one or more durations (paper sec. IV, ref. [4]).

Input: the step length k [m] of each library entry, and over a library of several
single-support durations (a folder of files, :class:`crunner_gym.primitives.grid.LibraryGrid`)
its duration ssp [s]: every duration's parameterization has the same free parameters on the
same knots per phase, so one generator covers them (:mod:`crunner_gym.primitives.generators`). Output: the entry's free OCP
parameters x (``library.data["x"]``, 72 numbers: base and swing-foot B-spline
control points [m, rad] and the load-sharing weight alpha of eq. (9)). They
are the parameters *after* the cyclic projection of
:class:`crunner_gym.primitives.parameterization.StepParameterization`: the full control vector is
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
(:meth:`crunner_gym.primitives.generators.Generator.fit`). Over durations the breaks of each
file are joined into curves k_j(ssp) where every file has as many
(:func:`~crunner_gym.primitives.generators.break_curves`); otherwise the fit is over one branch
and :attr:`PrimitiveDataset.breaks_note` says why. Over durations the PCA keeps every component
(:meth:`PrimitiveDataset.n_components`): the 1-D rule kept 59 of the 64 the 65 entries of the
first 2-D library spanned, and the truncation alone moved the grid entries by 3.3e-4 of a
parameter's spread.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from crunner_gym.primitives.generators import break_curves, choose_n_components
from crunner_gym.primitives.grid import LibraryGrid
from crunner_gym.primitives.library import PrimitiveLibrary
from optimization.library import make_ocp, duration_mapping


@dataclass(frozen=True)
class PrimitiveDataset:
    """The entries of a library over one or more durations: k [m], ssp [s], x, cost per entry
    (sorted by ssp, then k), the durations, the branch breaks (n_breaks, n_durations) [m], the
    grid of libraries and its fingerprint (:attr:`LibraryGrid.fingerprint`)."""

    step_length_m: np.ndarray
    ssp_s: np.ndarray
    x: np.ndarray
    cost: np.ndarray
    durations_s: np.ndarray
    breaks_m: np.ndarray
    breaks_note: str
    grid: LibraryGrid
    fingerprint: str

    @classmethod
    def from_library(cls, library: PrimitiveLibrary | LibraryGrid | str | Path) -> "PrimitiveDataset":
        """From a library, a grid, a library file or a folder of them (:meth:`LibraryGrid.load`)."""
        grid = LibraryGrid.load(library)
        libs = grid.libraries
        durations = np.array([round(float(lib.ocp_config.timing.ssp_s), 6) for lib in libs])
        breaks, note = libs[0].breaks_m[:, None], ""
        if len(libs) > 1:
            try:
                breaks = break_curves(durations, [lib.breaks_m for lib in libs])
            except ValueError as exc:
                breaks, note = np.zeros((0, len(durations))), f"one branch: {exc}"
        return cls(np.concatenate([lib.step_lengths for lib in libs]),
                   np.concatenate([np.full(len(lib.step_lengths), d) for d, lib in zip(durations, libs)]),
                   np.concatenate([lib.data["x"] for lib in libs]).astype(float),
                   np.concatenate([lib.data["cost"] for lib in libs]).astype(float),
                   durations, breaks, note, grid, grid.fingerprint)

    @property
    def over_durations(self) -> bool:
        """More than one duration: the generators' inputs are (k, ssp), else k alone."""
        return len(self.durations_s) > 1

    def fit_kwargs(self, keep: np.ndarray | slice = slice(None)) -> dict:
        """The arguments of :meth:`Generator.fit` for the entries ``keep``: k, x, the breaks and
        (over durations) the durations."""
        return {"k_m": self.step_length_m[keep], "P": self.x[keep], "breaks_m": self.breaks_m,
                "ssp_s": self.ssp_s[keep] if self.over_durations else None}

    def ssp_or_none(self, ssp_s):
        """``ssp_s`` over durations, None over k alone (a generator's second input)."""
        return ssp_s if self.over_durations else None

    def n_components(self) -> int:
        """The generators' PCA components (module docstring): over k alone the fewest explaining
        :data:`~crunner_gym.primitives.generators.pca.MIN_EXPLAINED` of the variance, over
        durations all of them."""
        return int(self.x.shape[1]) if self.over_durations else choose_n_components(self.x)

    def ocp_mapping(self, ssp_s: float) -> dict:
        """The OCP YAML mapping of a step of duration ``ssp_s`` [s] (any, not only the files'):
        the first file's, time-scaled (:func:`optimization.library.duration_mapping`)."""
        return duration_mapping(self.grid.libraries[0].meta["ocp"], ssp_s)

    def robot_mapping(self) -> dict:
        return self.grid.libraries[0].meta["robot"]

    def ocp(self, ssp_s: float):
        """The (unsolved) OCP of duration ``ssp_s``: its parameterization and fine-grid check."""
        return make_ocp(self.robot_mapping(), self.ocp_mapping(ssp_s))
