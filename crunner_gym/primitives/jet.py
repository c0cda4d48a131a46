"""Truncated Taylor arithmetic in time ("jets"): exact time derivatives without casadi.

A :class:`Jet` holds the Taylor coefficients c_k = f^(k)(t) / k!, k = 0..n, of a
scalar function of time. Arithmetic on jets propagates them exactly (automatic
differentiation in Taylor mode), so from a spline's derivatives one gets the
exact derivatives of the base pose, the joint angles, the inverse dynamics O of
eq. (2) and its time derivatives of eq. (11), and hence the motor torque of
eq. (10).

The coefficients may be floats, NumPy arrays (one entry per sample time: a
whole trajectory at once) or casadi SX scalars (the same code then builds the
OCP's expressions, :mod:`optimization.ocp`); elementary functions of the leading
coefficient are NumPy's ufuncs, which casadi values answer with casadi's own
functions (``optimization`` selects casadi's NumPy mode for that, so this
runtime module never imports casadi).
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np


class Jet:
    """Taylor coefficients [f, f', f''/2, ..., f^(n)/n!] of a scalar function of time."""

    __slots__ = ("c",)
    __array_priority__ = 1000   # numpy scalar * Jet -> Jet.__rmul__

    def __init__(self, coeffs: Sequence[Any]):
        self.c = list(coeffs)

    @classmethod
    def from_derivatives(cls, derivs: Sequence[Any]) -> "Jet":
        """Jet from [f, f', f'', ...] (time derivatives, not Taylor coefficients)."""
        fact = 1.0
        out = []
        for k, d in enumerate(derivs):
            fact *= max(k, 1)
            out.append(d * (1.0 / fact))
        return cls(out)

    @classmethod
    def const(cls, value: Any, order: int) -> "Jet":
        return cls([value] + [0.0] * order)

    @property
    def order(self) -> int:
        return len(self.c) - 1

    def deriv(self, k: int = 0) -> Any:
        """The k-th time derivative f^(k)."""
        return self.c[k] * float(np.prod(np.arange(1, k + 1)))

    def derivatives(self) -> list:
        return [self.deriv(k) for k in range(len(self.c))]

    def d(self) -> "Jet":
        """The jet of df/dt (one order less)."""
        return Jet([(k + 1) * self.c[k + 1] for k in range(self.order)])

    # ---- arithmetic ------------------------------------------------------------------
    def __add__(self, o: Any) -> "Jet":
        if isinstance(o, Jet):
            n = min(len(self.c), len(o.c))
            return Jet([self.c[k] + o.c[k] for k in range(n)])
        return Jet([self.c[0] + o] + self.c[1:])

    __radd__ = __add__

    def __neg__(self) -> "Jet":
        return Jet([-a for a in self.c])

    def __sub__(self, o: Any) -> "Jet":
        return self + (-o)

    def __rsub__(self, o: Any) -> "Jet":
        return (-self) + o

    def __mul__(self, o: Any) -> "Jet":
        if isinstance(o, Jet):
            n = min(len(self.c), len(o.c))
            a, b = self.c, o.c
            return Jet([sum_(a[i] * b[k - i] for i in range(k + 1)) for k in range(n)])
        return Jet([a * o for a in self.c])

    __rmul__ = __mul__

    def __truediv__(self, o: Any) -> "Jet":
        if isinstance(o, Jet):
            return self * o.reciprocal()
        return self * (1.0 / o)

    def __rtruediv__(self, o: Any) -> "Jet":
        return self.reciprocal() * o

    def reciprocal(self) -> "Jet":
        """1 / f: r_0 = 1/u_0, r_k = -(sum_{j=1..k} u_j r_{k-j}) / u_0."""
        u = self.c
        inv0 = 1.0 / u[0]
        r = [inv0]
        for k in range(1, len(u)):
            r.append(-sum_(u[j] * r[k - j] for j in range(1, k + 1)) * inv0)
        return Jet(r)

    def sqrt(self) -> "Jet":
        """sqrt(f): s_0 = sqrt(u_0), s_k = (u_k - sum_{j=1..k-1} s_j s_{k-j}) / (2 s_0)."""
        u = self.c
        s = [_elementary('sqrt', u[0])]
        half_inv = 0.5 / s[0]
        for k in range(1, len(u)):
            s.append((u[k] - sum_(s[j] * s[k - j] for j in range(1, k))) * half_inv)
        return Jet(s)

    def sin_cos(self) -> tuple["Jet", "Jet"]:
        """(sin f, cos f) by k s_k = sum j u_j c_{k-j}, k c_k = -sum j u_j s_{k-j}."""
        u = self.c
        s, c = [_elementary('sin', u[0])], [_elementary('cos', u[0])]
        for k in range(1, len(u)):
            s.append(sum_(j * u[j] * c[k - j] for j in range(1, k + 1)) * (1.0 / k))
            c.append(-sum_(j * u[j] * s[k - j] for j in range(1, k + 1)) * (1.0 / k))
        return Jet(s), Jet(c)

    def sin(self) -> "Jet":
        return self.sin_cos()[0]

    def cos(self) -> "Jet":
        return self.sin_cos()[1]

    def arccos(self) -> "Jet":
        """arccos f, integrating (arccos u)' = -u' / sqrt(1 - u^2)."""
        g = -(1.0 - self * self).sqrt().reciprocal()
        return _integrate(_elementary('arccos', self.c[0]), self, g)


def arctan2(y: Jet, x: Jet) -> Jet:
    """atan2(y, x) of jets, integrating (x y' - y x') / (x^2 + y^2)."""
    rate = (x * y.d() - y * x.d()) / (x * x + y * y)
    return Jet([_elementary('arctan2', y.c[0], x.c[0])] + [rate.c[k - 1] * (1.0 / k) for k in range(1, len(y.c))])


def _integrate(f0: Any, u: Jet, g: Jet) -> Jet:
    """Jet of f with f(0) = f0 and f' = g(t) u'(t): k f_k = sum_{j=1..k} j u_j g_{k-j}."""
    f = [f0]
    for k in range(1, len(u.c)):
        f.append(sum_(j * u.c[j] * g.c[k - j] for j in range(1, k + 1)) * (1.0 / k))
    return Jet(f)


def _elementary(name: str, *args: Any) -> Any:
    """An elementary function of Taylor coefficients: NumPy's ufunc (casadi values dispatch
    to casadi's own function through NumPy's protocol)."""
    return getattr(np, name)(*args)


def sum_(terms) -> Any:
    """Sum of an iterable without a leading integer 0 (keeps casadi and NumPy types); 0.0 if empty."""
    it = iter(terms)
    total = next(it, 0.0)
    for t in it:
        total = total + t
    return total
