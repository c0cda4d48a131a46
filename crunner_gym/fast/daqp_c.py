"""DAQP through its C interface, callable from compiled kernels (the force QP of eq. (20)-(21)).

The ``daqp`` wheel is a Cython extension that exports DAQP's C functions; this module binds the
five it needs (the two of every solve as external functions of the compiled code, their
addresses registered with LLVM, so that the kernels that call them are cached) and keeps a
workspace in plain NumPy buffers: the ``DAQPWorkspace`` (zeroed, as the wheel's ``calloc``), the
``DAQPProblem`` pointing at the caller's arrays, the ``DAQPResult`` pointing at ``x`` and
``lam``. A solve is what ``daqp.Model.update(...)`` then ``daqp.Model.solve()`` do (the same
two C calls, ``daqp_update_ldp`` with the mask of the data given and ``daqp_solve``), so its
results are bit for bit the wheel's (``tests/test_qp.py`` holds them side by side); it costs
about 1 us instead of about 3.5 us through the Python wrapper.

Struct layouts are DAQP's ``include/types.h`` and ``include/api.h`` (x86-64, double
``c_float``): ``DAQPProblem`` {int n, m, ms; double *H, *f, *A, *bupper, *blower; int *sense,
*break_points; int nh, problem_type}, ``DAQPResult`` {double *x, *lam; double fval,
soft_slack; int exitflag, iter, nodes; double solve_time, setup_time}. Pointers pass as 64-bit
integers (the same registers as pointers in the System V ABI).
"""

from __future__ import annotations

import ctypes
import importlib.metadata
import weakref

import daqp
import llvmlite.binding as llvm
import numba as nb
import numpy as np

UPDATE_RINV, UPDATE_M, UPDATE_V, UPDATE_D = 1, 2, 4, 8        # DAQP_UPDATE_* of constants.h
UPDATE_DATA = UPDATE_M | UPDATE_V | UPDATE_D                  # A, f, bounds (the Hessian kept)
UPDATE_ALL = UPDATE_RINV | UPDATE_DATA                        # with a new Hessian
OPTIMAL = 1                                                   # exit flag of a solved problem
WORKSPACE_BYTES = 4096      # >= sizeof(DAQPWorkspace) (its fields, pointers and ints, take well under 1 kB)
RES_EXITFLAG = 8            # DAQPResult.exitflag as an int32 index
_PTR = ctypes.c_int64
LAYOUT_VERSION = "0.11."    # the daqp release whose struct layouts the docstring gives

if not importlib.metadata.version("daqp").startswith(LAYOUT_VERSION):
    raise ImportError(f"crunner_gym needs daqp {LAYOUT_VERSION}x (its C structs are read at that release's "
                      f"layout), found {importlib.metadata.version('daqp')}: pip install 'daqp>=0.11,<0.12'")
_lib = ctypes.CDLL(daqp.__file__)


def _bind(name: str, restype, *argtypes):
    f = getattr(_lib, name)
    f.restype, f.argtypes = restype, list(argtypes)
    return f


allocate_settings = _bind("allocate_daqp_settings", None, _PTR)
setup_main = _bind("setup_daqp_main", ctypes.c_int, _PTR, _PTR, _PTR, ctypes.c_int)
_free_workspace = _bind("free_daqp_workspace", None, _PTR)
_free_ldp = _bind("free_daqp_ldp", None, _PTR)


def _external(name: str, signature) -> nb.types.ExternalFunction:
    """DAQP's C function ``name`` for compiled code: its address registered with LLVM under its
    name, so the kernels call it by name and stay cacheable (a ctypes object in a kernel is not)."""
    llvm.add_symbol(name, ctypes.cast(getattr(_lib, name), ctypes.c_void_p).value)
    return nb.types.ExternalFunction(name, signature)


update_ldp = _external("daqp_update_ldp", nb.types.int32(nb.types.int32, nb.types.int64, nb.types.int64))
daqp_solve = _external("daqp_solve", nb.types.void(nb.types.int64, nb.types.int64))


class SetupError(RuntimeError):
    """DAQP's setup failed (its exit flag in the message)."""


def _release(work: np.ndarray) -> None:
    """What the wheel's ``Model.__dealloc__`` frees (the workspace's own memory is ``work``)."""
    _free_workspace(work.ctypes.data)
    _free_ldp(work.ctypes.data)


class Workspace:
    """One DAQP problem set up once (``daqp.Model.setup(H, f, A, bu, bl, sense)``), solved again
    after its arrays were changed in place: the arrays are the caller's and must stay where they
    are (they are kept here). ``ptrs`` [workspace, problem, result] addresses, ``x`` (n,) and
    ``lam`` (m,) the solution, ``res32`` the result struct as int32 (exit flag at
    :data:`RES_EXITFLAG`): what :func:`solve` takes."""

    def __init__(self, H: np.ndarray, f: np.ndarray, A: np.ndarray, bu: np.ndarray, bl: np.ndarray,
                 sense: np.ndarray):
        for name, a, dtype in (("H", H, np.float64), ("f", f, np.float64), ("A", A, np.float64),
                               ("bu", bu, np.float64), ("bl", bl, np.float64), ("sense", sense, np.int32)):
            if a.dtype != dtype or not a.flags.c_contiguous:
                raise ValueError(f"{name} must be a C-contiguous {np.dtype(dtype).name} array")
        n, m, mA = H.shape[0], bu.shape[0], A.shape[0]
        self._arrays = [H, f, A, bu, bl, sense]
        self.x, self.lam = np.zeros(n), np.zeros(m)
        self._work = np.zeros(WORKSPACE_BYTES, dtype=np.uint8)
        self._qp = np.zeros(10, dtype=np.int64)
        self._res = np.zeros(8, dtype=np.int64)
        self._no_breaks = np.zeros(1, dtype=np.int32)
        q32 = self._qp.view(np.int32)
        q32[0], q32[1], q32[2] = n, m, m - mA                  # n, m, ms (nh = problem_type = 0)
        self._qp[2:9] = [a.ctypes.data for a in (H, f, A, bu, bl, sense, self._no_breaks)]
        self._res[0], self._res[1] = self.x.ctypes.data, self.lam.ctypes.data
        self.res32 = self._res.view(np.int32)
        self.ptrs = np.array([self._work.ctypes.data, self._qp.ctypes.data, self._res.ctypes.data], dtype=np.int64)
        allocate_settings(self._work.ctypes.data)
        setup_time = np.zeros(1)
        flag = setup_main(self._qp.ctypes.data, self._work.ctypes.data, setup_time.ctypes.data, 0)
        if flag < 0:
            raise SetupError(f"DAQP setup failed (exit flag {flag})")
        weakref.finalize(self, _release, self._work)

    def __reduce__(self):
        raise TypeError("a DAQP C workspace points into its own memory and cannot be pickled or copied; "
                        "set up a new one (crunner_gym.control.wrench_qp.WrenchQP replays its solves)")

    def point_at(self, H: np.ndarray | None = None, f: np.ndarray | None = None) -> None:
        """Let the problem read its Hessian or its linear term from another array (kept here),
        as ``daqp.Model.update(H=..., f=...)`` does."""
        for slot, a in ((2, H), (3, f)):
            if a is not None:
                if a.dtype != np.float64 or not a.flags.c_contiguous:
                    raise ValueError("H and f must be C-contiguous float64 arrays")
                self._arrays.append(a)
                self._qp[slot] = a.ctypes.data

    def solve(self, mask: int = UPDATE_DATA) -> int:
        """Update (``mask``: which data changed) and solve; returns DAQP's exit flag."""
        return solve(self.ptrs, np.int32(mask), self.res32)


@nb.njit(cache=True)
def solve(ptrs, mask, res32):
    """``daqp_update_ldp(mask)`` then ``daqp_solve`` on the workspace at ``ptrs`` (:class:`Workspace`);
    returns the exit flag (the solution is in the workspace's ``x`` and ``lam``)."""
    update_ldp(mask, ptrs[0], ptrs[1])
    daqp_solve(ptrs[2], ptrs[0])
    return res32[RES_EXITFLAG]


def warm_up() -> None:
    """Compile the kernel (on a 1-variable problem)."""
    ws = Workspace(np.eye(1), np.zeros(1), np.ones((1, 1)), np.ones(1), np.full(1, -1e30), np.zeros(1, dtype=np.int32))
    ws.solve()
