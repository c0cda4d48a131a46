"""``crunner gait-variants``: posture, vertical motion, stance load and work of primitive libraries.

For each library file (default: the shipped one) and each of its entries (one cyclic step
of length k, :class:`~crunner_gym.primitives.library.PrimitiveLibrary`), evaluated with
NumPy on a grid of ``--dt``:

* ``cost``: Gamma of eq. (5) as stored [N^2 m^2 s];
* ``peak_abs_pitch_deg`` and the pitch range: the trunk pitch (+ = leaning forward);
* ``com_z_excursion_m``: max - min of the CoM height over the step (planar link model);
  ``com_z_climb_m`` the total rise (sum of the upward CoM motion; a bounce counts each time)
  and ``lift_work_J`` = m g com_z_climb_m, the part of the link work that only lifts the CoM;
* ``peak_f_z_bw``: the largest normal force of one foot, ``peak_f_z_total_bw`` of both
  feet together, in body weights m g;
* ``knee_min_deg``: the least knee flexion of either leg (the crouch), ``hip_z_mean_m``;
* ``link_work_J``: the planned positive link work sum_j int max(q-dot_j tau_j, 0) dt per step
  (``link_work_per_joint_J`` in LINK_JOINTS order) and ``mech_work_J`` the same on the motor
  side (theta-dot_j tau_m,j); ``cot_link_planned`` / ``cot_mech_planned`` = work / (m g k)
  (the CoT of walking that primitive; ``None`` at k = 0).

Per library also: the shaping of its OCP (:class:`~crunner_gym.primitives.ocp_config.Shaping`),
the feasible step-length range (the entries; the step lengths the OCP failed on, from the
metadata) and the cost at ``--cost-at`` (linear between entries). With ``--walk`` each
library is walked (``crunner walk --library FILE``, the whole system, planner as configured)
at ``--speed`` for ``--distance`` and the three measured CoT figures are reported, with
whether it fell.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("libraries", nargs="*", default=None,
                   help="primitive library files (default: the shipped optimization/data/primitives.npz)")
    p.add_argument("--dt", type=float, default=0.001, help="evaluation grid of each step [s]")
    p.add_argument("--cost-at", type=float, default=0.15,
                   help="step length [m] at which each library's cost is reported (linear between entries)")
    p.add_argument("--walk", action="store_true",
                   help="also walk each library (the whole system) and report the measured CoT")
    p.add_argument("--speed", type=float, default=0.175, help="with --walk: target speed [m/s] (paper: 0.175)")
    p.add_argument("--distance", type=float, default=18.0, help="with --walk: distance to walk [m] (paper: 18)")
    p.add_argument("--warmup-s", type=float, default=8.0, help="with --walk: time excluded from the CoT [s]")
    p.add_argument("--no-entries", action="store_true", help="omit the per-entry table (summaries only)")


def entry_figures(primitive, dt_s: float = 0.001) -> dict:
    """The figures of one primitive (see the module docstring)."""
    import numpy as np

    from crunner_gym.primitives.dynamics import com
    from crunner_gym.primitives.parameterization import walking_step
    from crunner_gym.robot.params import GRAVITY_M_S2

    T = primitive.duration_s
    t = np.linspace(0.0, T, max(2, int(round(T / dt_s))) + 1)
    e = primitive.evaluate(t)
    model = primitive.robot.model
    out = walking_step(primitive.robot, *primitive.par.jets(primitive.controls, t))
    com_z = np.asarray(com(model, out["kin"])[1].c[0], dtype=float)
    weight = model.total_mass * GRAVITY_M_S2
    pitch = e["y"][:, 2]
    f_z = e["wrench"][:, :, 1]
    link = np.trapezoid(np.maximum(e["dq"] * e["tau"], 0.0), t, axis=0)
    mech = np.trapezoid(np.maximum(e["dtheta"] * e["tau_m"], 0.0), t, axis=0)
    knees = np.degrees(e["q"][:, [1, 4]])
    climb = np.sum(np.maximum(np.diff(com_z), 0.0))
    k = primitive.step_length_m
    per_m = weight * k
    return {"step_length_m": k, "speed_m_s": k / T, "cost": float(primitive.figures.get("cost", np.nan)),
            "peak_abs_pitch_deg": float(np.degrees(np.max(np.abs(pitch)))),
            "pitch_min_deg": float(np.degrees(pitch.min())), "pitch_max_deg": float(np.degrees(pitch.max())),
            "com_z_excursion_m": float(com_z.max() - com_z.min()), "com_z_mean_m": float(com_z.mean()),
            "com_z_climb_m": float(climb), "lift_work_J": float(weight * climb),
            "hip_z_mean_m": float(e["y"][:, 1].mean()),
            "peak_f_z_bw": float(f_z.max() / weight), "peak_f_z_total_bw": float(f_z.sum(axis=1).max() / weight),
            "min_f_z_total_bw": float(f_z.sum(axis=1).min() / weight),
            "knee_min_deg": float(knees.min()), "knee_max_deg": float(knees.max()),
            "link_work_J": float(link.sum()), "link_work_per_joint_J": [float(v) for v in link],
            "mech_work_J": float(mech.sum()),
            "cot_link_planned": float(link.sum() / per_m) if k > 0 else None,
            "cot_mech_planned": float(mech.sum() / per_m) if k > 0 else None}


def _interp(ks, values, at: float):
    import numpy as np

    ks, values = np.asarray(ks, float), np.asarray(values, float)
    if not ks[0] - 1e-9 <= at <= ks[-1] + 1e-9:
        return None
    return float(np.interp(at, ks, values))


def library_figures(path, dt_s: float = 0.001, cost_at_m: float = 0.15, entries: bool = True) -> dict:
    """Per-entry figures and the summary of one library file."""
    import dataclasses

    import numpy as np

    from crunner_gym.primitives.library import PrimitiveLibrary

    lib = PrimitiveLibrary(path)
    rows = [entry_figures(lib.primitive(k), dt_s) for k in lib.step_lengths]
    ks = [r["step_length_m"] for r in rows]
    key = lambda name: [r[name] for r in rows]  # noqa: E731
    near = int(np.argmin(np.abs(np.asarray(ks) - cost_at_m)))
    out = {"library": str(path), "name": Path(path).stem, "shaping": dataclasses.asdict(lib.ocp_config.shaping),
           "actuation": lib.ocp_config.actuation, "n_entries": len(rows),
           "feasible_step_m": [min(ks), max(ks)], "feasible_speed_m_s": [min(ks) / lib.par.duration_s,
                                                                          max(ks) / lib.par.duration_s],
           "step_lengths_m": ks, "infeasible_m": sorted(float(k) for k in lib.meta.get("infeasible", {})),
           "cost_at_m": cost_at_m, "cost_at": _interp(ks, key("cost"), cost_at_m),
           "at_nearest_entry": {n: rows[near][n] for n in ("step_length_m", "peak_abs_pitch_deg", "com_z_excursion_m",
                                                           "peak_f_z_bw", "knee_min_deg", "link_work_J",
                                                           "cot_link_planned")},
           "peak_abs_pitch_deg": float(max(key("peak_abs_pitch_deg"))),
           "com_z_excursion_max_m": float(max(key("com_z_excursion_m"))),
           "peak_f_z_bw": float(max(key("peak_f_z_bw")))}
    if entries:
        out["entries"] = rows
    return out


def run(args: argparse.Namespace) -> dict:
    from crunner_gym.paths import PRIMITIVE_LIBRARY

    if not (args.dt > 0 and args.speed > 0 and args.distance > 0 and args.warmup_s >= 0):
        raise SystemExit("--dt, --speed and --distance must be > 0, --warmup-s >= 0")
    paths = args.libraries or [str(PRIMITIVE_LIBRARY)]
    libraries = [library_figures(p, args.dt, args.cost_at, not args.no_entries) for p in paths]
    result = {"libraries": libraries, "walked": bool(args.walk)}
    if args.walk:
        from crunner_gym.experiments.walk import walk

        ok = True
        for lib in libraries:
            fig, _ = walk(args.speed, args.distance, None, None, args.warmup_s, None, log=False,
                          library_path=lib["library"])
            lib["walk"] = {k: fig.get(k) for k in ("success", "fell", "reached", "distance_m", "mean_speed_mps",
                                                   "target_speed_mps", "cot_link", "cot_mech", "cot_electric",
                                                   "cot_link_net", "cot_mech_net", "qp_infeasible_ticks",
                                                   "limit_violations", "primitive_clamps")}
            ok = ok and bool(fig.get("success"))
        result["success"] = ok
    return result
