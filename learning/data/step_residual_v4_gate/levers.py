"""Scripted residuals on push-eval's protocol: the MPC (the protocol's best controller) walking
``CRunnerFootstepPush-v3`` on the 1-D library (or, ``--library 2d``, on the 2-D one), each
decision's action a fixed rule of the CoM velocity error v_err (observation 43, m/s):

- ``zero``: the MPC alone;
- ``damp:A``: the damping residual A at every decision (A in [-1, 1]: -1 xi 0.1, 0 the configured 0.7, +1 1.0);
- ``land:K``: the landing residual clip(K v_err, -1, 1) (x 0.1 m);
- ``timing:K``: the next single support's residual clip(K v_err, -1, 1) (x 0.1 s; no effect on a 1-D library);
- ``a+b``: both rules, each on its own residual.

``--max-shift M`` raises eq. (17)'s bound on the landing shift (``walking.adjustment.max_m``,
0.2 m). Prints one JSON object: per rule the success rate at each signed impulse over the
protocol's 4 gait phases x 2 trials. Run from the repository root:

    python learning/data/step_residual_v4_gate/levers.py --json --rules zero damp:1 land:1 --impulses 25 30 -30
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

import crunner_gym  # noqa: F401  (registers the ids)
from crunner_gym.benchmark import PushProtocol, impulse_key, push_trial, trial_env
from crunner_gym.envs.footstep import FOOTSTEP_OBSERVATION

ENV_ID = "CRunnerFootstepPush-v3"
V_ERR = FOOTSTEP_OBSERVATION["velocity_error"]
RESIDUAL = {"damp": "damping", "land": "landing", "timing": "timing"}


def rule(text: str):
    """(residual name, observation -> action entry) of one rule ``kind:value``."""
    kind, _, value = text.partition(":")
    if kind not in RESIDUAL or not value:
        raise SystemExit(f"unknown rule {text!r}: damp:A, land:K or timing:K")
    v = float(value)
    if kind == "damp":
        return RESIDUAL[kind], lambda obs: v
    return RESIDUAL[kind], lambda obs: float(np.clip(v * obs[V_ERR], -1.0, 1.0))


def policy_of(text: str):
    """(residuals, policy) of a rule or rules joined by ``+``; ``zero``: the damping residual at 0."""
    parts = [("damping", lambda obs: 0.0)] if text == "zero" else [rule(p) for p in text.split("+")]
    return tuple(r for r, _ in parts), lambda obs: np.array([f(obs) for _, f in parts], dtype=np.float32)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--rules", nargs="+", default=["zero"])
    p.add_argument("--impulses", type=float, nargs="+", default=[25.0, 30.0, 35.0, -25.0, -30.0, -35.0])
    p.add_argument("--library", choices=("1d", "2d"), default="1d")
    p.add_argument("--max-shift", type=float, default=None, help="walking.adjustment.max_m [m]")
    p.add_argument("--json", action="store_true", help="print one JSON object (always)")
    args = p.parse_args()
    protocol = PushProtocol()
    _, kwargs = trial_env("mpc", protocol)
    kwargs["library"] = protocol.walked_library(args.library == "2d")
    if args.max_shift is not None:
        kwargs["walking"] = {"adjustment": {"max_m": args.max_shift}}
    rates = {}
    for text in args.rules:
        residuals, policy = policy_of(text)
        env_kwargs = {**kwargs, "residuals": residuals}
        rates[text] = {}
        for impulse in args.impulses:
            ok = [push_trial(ENV_ID, env_kwargs, impulse, phase, trial, protocol.duration_s, policy)["recovered"]
                  for trial in range(protocol.trials) for phase in protocol.phases]
            rates[text][impulse_key(impulse)] = sum(ok) / len(ok)
            print(f"{text} {impulse:+.0f} N s: {rates[text][impulse_key(impulse)]:.3f}", file=sys.stderr, flush=True)
    print(json.dumps({"library": kwargs["library"], "max_shift_m": args.max_shift, "trials_per_impulse":
                      protocol.trials * len(protocol.phases), "success_rate": rates}))


if __name__ == "__main__":
    main()
