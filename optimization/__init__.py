"""Offline optimization: cyclic walking primitives of the SEA biped (paper sec. IV).

The OCP's expressions are built by the runtime's Jet formulas
(:mod:`crunner_gym.primitives.jet`) on casadi values, whose elementary functions are
NumPy ufuncs: casadi's legacy NumPy mode, selected here once for the package, answers
them with casadi's own functions on casadi values, silently.
"""

try:
    import casadi as _casadi
except ImportError:        # only the OCP needs casadi (the [optimization] extra)
    _casadi = None
if _casadi is not None and hasattr(_casadi.GlobalOptions, "setNumpyMode"):   # casadi >= 3.8
    _casadi.GlobalOptions.setNumpyMode(-1)
