"""``crunner stiffness``: the stiffness design figures of the paper's sec. VI and VIII.

At the typical single-support posture (ROBOT-ESTIMATE.md, right leg stance):
the intrinsic K_CoM of eq. (25) (swing springs in series, and stance springs
only) beside the paper's eq. (32), the swing-foot stiffness (28), the
Cartesian mass (29) with the damping of ratio ``--xi``, K_x,opt of eq. (33)-(34)
analytically and numerically, and the biarticulation fit of eq. (35)-(37)
beside the paper's K_opt (and that K_opt projected on this model).
"""

from __future__ import annotations

import argparse

K_OPT_PAPER = [[200.0, 141.0, 0.0], [141.0, 200.0, 133.0], [0.0, 133.0, 234.0]]                  # eq. (37)
K_COM_OPT_SSP_PAPER = [[837.0, 45.0, -404.0], [45.0, 1097.0, 237.0], [-404.0, 237.0, 282.0]]      # eq. (37)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--xi", type=float, default=0.3, help="damping ratio of the CoM impedance (paper: 0.3)")
    p.add_argument("--s-rem", type=float, default=0.1, help="remaining support s_rem [m] for the numeric K_x,opt")


def run(args: argparse.Namespace) -> dict:
    import numpy as np

    from crunner_gym.control import stiffness as st
    from crunner_gym.robot.params import load_robot
    from crunner_gym.robot.pinocchio_model import build_link_model
    from optimization.biarticulation import fit_biarticulation, project

    robot = load_robot()
    model = build_link_model(robot)
    data = model.createData()
    y = st.typical_configuration(robot, "r")
    springs = st.joint_springs(robot)
    k_com = st.k_com_ssp(model, data, y, springs, "r")
    k_com_stance = st.k_com_ssp(model, data, y, springs, "r", swing_springs=False)
    K, D = st.intrinsic_com_impedance(model, data, y, springs, "r", args.xi)
    h = st.com_height(model, data, y)
    mass = robot.total_mass_kg
    J = st.constrained_com_jacobian(model, data, y, "r")
    k_x = st.k_x_opt(mass, h)
    fit = fit_biarticulation([J], k_x)
    paper = np.array(st.K_COM_SSP_PAPER)     # eq. (32)
    return {"posture_y": y, "com_height_m": h, "mass_kg": mass,
            "k_com_ssp": k_com, "k_com_ssp_paper_eq32": paper,
            "k_com_ssp_rel_error": np.abs(k_com - paper) / np.abs(paper),
            "k_com_ssp_stance_springs_only": k_com_stance,
            "k_com_ssp_stance_only_rel_error": np.abs(k_com_stance - paper) / np.abs(paper),
            "k_swing_foot": st.k_swing_foot(model, data, y, springs, "r"),
            "m_cart_com": st.cartesian_mass_com(model, data, y, "r"), "d_com": D, "xi": args.xi,
            "k_x_opt_N_per_m": k_x, "k_x_opt_numeric_N_per_m": st.k_x_opt_numeric(mass, h, args.s_rem),
            "k_x_opt_paper_N_per_m": 700.0,
            "biarticulation_k_opt": fit.k_leg, "biarticulation_k_com_target": fit.k_com_target,
            "biarticulation_k_com_opt_ssp": fit.k_com[0], "biarticulation_residual": fit.residual,
            "biarticulation_success": fit.success,
            "paper_k_opt_eq37": np.array(K_OPT_PAPER), "paper_k_com_opt_ssp_eq37": np.array(K_COM_OPT_SSP_PAPER),
            "paper_k_opt_projected_here": project(J, np.array(K_OPT_PAPER))}
