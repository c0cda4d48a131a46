"""``crunner model --out PATH``: write the MJCF that the simulation uses."""

from __future__ import annotations

import argparse

from crunner_gym.robot.params import DEFAULT_ROBOT_YAML


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", default="out/crunner.xml", help="MJCF file to write (default: %(default)s)")
    p.add_argument("--robot", default=str(DEFAULT_ROBOT_YAML), help="robot config YAML")


def run(args: argparse.Namespace) -> dict:
    from crunner_gym.robot.mjcf import write_mjcf
    from crunner_gym.robot.params import load_robot
    from crunner_gym.robot.sim import CRunnerSim

    params = load_robot(args.robot)
    path = write_mjcf(params, args.out)
    sim = CRunnerSim(params)
    m = sim.model
    return {"path": str(path), "nq": m.nq, "nv": m.nv, "nu": m.nu,
            "total_mass_kg": sim.total_mass_kg, "timestep_s": m.opt.timestep,
            "joints": [m.joint(i).name for i in range(m.njnt)]}
