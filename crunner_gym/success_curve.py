"""A success-versus-impulse curve that uses every trial: the logistic fit of push recovery.

Per direction the trials' outcomes y (1 recovered, 0 fell) at impulse magnitudes m [N s] are
fitted by maximum likelihood with

    P(recovered | m) = 1 / (1 + exp(-(a + b m))),

and the curve gives the impulse at a success rate p: m_p = (log(p / (1 - p)) - a) / b, here at
50 % and 90 % (:func:`fit_success`). The 90 % impulse's interval is a seeded bootstrap
(:data:`BOOTSTRAP_RESAMPLES` resamples of the trials with replacement, the
:data:`CI_PERCENTILES` percentiles of the resamples' m_90).

Where the maximum-likelihood fit does not exist, the result says so (``status``) and gives what
the data do say:

- ``all_recovered`` / ``none_recovered``: every trial recovered / none did; no impulse (None);
- ``separated``: every success at a smaller impulse than every failure (or equal), so the
  likelihood grows without bound as the curve steepens into a step: m_50 and m_90 are the
  step's place, midway between the largest success and the smallest failure;
- ``not_decreasing``: the fitted success does not fall with the impulse (b >= 0); no impulse.

A bootstrap resample that is degenerate counts with its step (separated), the largest impulse
tried (all recovered: m_90 at least that) or 0 (none recovered).
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
from scipy.optimize import minimize

BOOTSTRAP_RESAMPLES = 200
BOOTSTRAP_SEED = 0
CI_PERCENTILES = (5.0, 95.0)
STATUSES = ("fit", "separated", "all_recovered", "none_recovered", "not_decreasing", "no_trials")


def _logit(p: float) -> float:
    return math.log(p / (1.0 - p))


def _mle(m: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """(a, b [1/N s]) maximizing the Bernoulli likelihood of ``y`` at ``m`` (a fit that exists)."""
    scale = max(float(np.max(m)), 1.0)      # fitted on m / scale: both parameters of order 1
    x = m / scale

    def nll(theta):
        z = theta[0] + theta[1] * x
        # -log L = sum log(1 + e^z) - y z, written stably; its gradient through sigmoid(z)
        value = float(np.sum(np.logaddexp(0.0, z) - y * z))
        r = 1.0 / (1.0 + np.exp(-z)) - y
        return value, np.array([r.sum(), (r * x).sum()])

    a, b = minimize(nll, np.zeros(2), jac=True, method="BFGS", options={"gtol": 1e-10}).x
    return float(a), float(b) / scale


def _curve(m: np.ndarray, y: np.ndarray) -> tuple[str, float | None, float | None, tuple[float, float] | None]:
    """(status, m_50, m_90, (a, b) or None) of one set of trials."""
    if len(m) == 0:
        return "no_trials", None, None, None
    if y.all():
        return "all_recovered", None, None, None
    if not y.any():
        return "none_recovered", None, None, None
    best, worst = float(m[y == 1].max()), float(m[y == 0].min())
    if best <= worst:
        step = 0.5 * (best + worst)
        return "separated", step, step, None
    a, b = _mle(m, y)
    if not b < 0.0:
        return "not_decreasing", None, None, (a, b)
    return "fit", (_logit(0.5) - a) / b, (_logit(0.9) - a) / b, (a, b)


def fit_success(magnitudes_Ns: Sequence[float], recovered: Sequence[bool],
                resamples: int = BOOTSTRAP_RESAMPLES, seed: int = BOOTSTRAP_SEED) -> dict:
    """The logistic curve of ``recovered`` (one per trial) over ``magnitudes_Ns`` (>= 0, the
    trial's impulse magnitude): {"status" (one of :data:`STATUSES`), "trials", "impulse_50_Ns",
    "impulse_90_Ns", "ci_90_Ns" ([lo, hi] of the bootstrap's m_90, None without an m_90),
    "intercept", "slope_per_Ns" (None without a fit)}."""
    m = np.asarray(magnitudes_Ns, dtype=float)
    y = np.asarray(recovered, dtype=float)
    if m.shape != y.shape or m.ndim != 1:
        raise ValueError(f"magnitudes_Ns and recovered must be 1-D and alike, got shapes {m.shape}, {y.shape}")
    if not np.all(np.isfinite(m)) or np.any(m < 0.0):
        raise ValueError("magnitudes_Ns must be finite and >= 0")
    status, m50, m90, params = _curve(m, y)
    ci = None
    if m90 is not None:
        rng = np.random.default_rng(seed)
        top = float(m.max())
        draws = []
        for _ in range(resamples):
            i = rng.integers(len(m), size=len(m))
            s, _, r90, _ = _curve(m[i], y[i])
            draws.append(top if s == "all_recovered" else 0.0 if s == "none_recovered" else r90)
        draws = [d for d in draws if d is not None]        # a not-decreasing resample says nothing
        if draws:
            lo, hi = np.percentile(draws, CI_PERCENTILES)
            ci = [float(lo), float(hi)]
    return {"status": status, "trials": int(len(m)), "impulse_50_Ns": m50, "impulse_90_Ns": m90, "ci_90_Ns": ci,
            "intercept": None if params is None else params[0],
            "slope_per_Ns": None if params is None else params[1]}


__all__ = ["BOOTSTRAP_RESAMPLES", "CI_PERCENTILES", "STATUSES", "fit_success"]
