"""The plant's tick compiled: the motor drive limits, then MuJoCo's ``mj_step2`` and ``mj_step1``
called from the kernel through MuJoCo's C API (:meth:`crunner_gym.robot.sim.CRunnerSim.step`).

``mj_step1`` and ``mj_step2`` are the C functions the ``mujoco`` bindings call (the same
library, ``libmujoco.so`` of the installed wheel), so the states are bit for bit those of the
bindings' calls; their addresses are registered with LLVM under their names, so the kernel
calls them by name and is cached. ``m_addr``, ``d_addr``: the ``mjModel*`` and ``mjData*``
(``MjModel._address``, ``MjData._address``).
"""

from __future__ import annotations

import ctypes
import glob
import os

import llvmlite.binding as llvm
import mujoco
import numba as nb
import numpy as np

from crunner_gym.fast import tick

_libs = sorted(glob.glob(os.path.join(os.path.dirname(mujoco.__file__), "libmujoco.so*")))
if not _libs:
    raise ImportError("the mujoco wheel's libmujoco.so was not found beside the package")
_lib = ctypes.CDLL(_libs[0])


def _external(name: str) -> nb.types.ExternalFunction:
    """MuJoCo's ``void name(const mjModel*, mjData*)`` for compiled code."""
    llvm.add_symbol(name, ctypes.cast(getattr(_lib, name), ctypes.c_void_p).value)
    return nb.types.ExternalFunction(name, nb.types.void(nb.types.int64, nb.types.int64))


mj_step1 = _external("mj_step1")
mj_step2 = _external("mj_step2")


@nb.njit(cache=True)
def drive_step(cmd, qpos, qvel, rotor_p, rotor_v, joint_p, torque_max, speed_max, deflection_max, n_torque, n_speed,
               n_link, applied, ctrl, m_addr, d_addr):
    """:func:`crunner_gym.fast.tick.drive` (its arguments, ``applied`` its output), the applied
    torque into ``ctrl`` too, then ``mj_step2`` and ``mj_step1``: one physics step with the
    kinematics of the new state. Returns the drive's flags; -1 (no step) for a command that is
    not finite."""
    flags = tick.drive(cmd, qpos, qvel, rotor_p, rotor_v, joint_p, torque_max, speed_max, deflection_max, n_torque,
                       n_speed, n_link, applied)
    if flags < 0:
        return flags
    for i in range(applied.shape[0]):
        ctrl[i] = applied[i]
    mj_step2(m_addr, d_addr)
    mj_step1(m_addr, d_addr)
    return flags


def warm_up() -> None:
    """Compile the kernel (on a one-body model)."""
    m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><body><joint name="j"/><geom size=".1" mass="1"/>'
                                       '</body></worldbody><actuator><motor joint="j"/></actuator></mujoco>')
    d = mujoco.MjData(m)
    i = np.zeros(6, dtype=np.int32)
    n = np.zeros(6, dtype=np.int64)
    drive_step(np.zeros(6), np.zeros(6), np.zeros(6), i, i, i, 1.0, 1.0, np.ones(6), n, n, n, np.zeros(6), np.zeros(6),
               m._address, d._address)
