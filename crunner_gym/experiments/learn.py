"""`crunner learn`: retrain the learned primitive generators, or evaluate them (paper sec. IV, ref. [4]).

``crunner learn`` fits the ``gp`` and ``nn`` generators (:mod:`learning.generators`) on
the primitive library (:mod:`learning.dataset`) and saves them to ``learning/data/gp``
and ``learning/data/nn``. ``crunner learn --evaluate --json`` scores ``gp``, ``nn``, the
``interp`` baseline (linear interpolation across the whole library) and
``interp_piecewise`` (the same between the branch breaks the learned models are
given, :func:`optimization.library.find_breaks`) on held-out step lengths against their re-optimized optima
(:mod:`learning.evaluation`; cached in ``learning/data/heldout.npz``,
``--recompute-heldout`` re-solves them, minutes of IPOPT). ``crunner learn --loo``
is the model selection that needs no held-out set: leave-one-out on the library
(``--gp-nu`` compares GP kernels).

``--recompute-heldout`` is a sweep (:mod:`crunner_gym.sweep`), one job per held-out step and
warm start: ``--workers`` local processes (default one per CPU), or ``--ray ADDRESS`` on a Ray
cluster, each worker building the OCP once; every solve goes into ``<cache stem>.sweep.json``
beside the cache as it finishes, ``--resume`` goes on from there after an interruption, and the
file is removed once the cache is written. A solve that fails twice is listed in ``failed``
(the cache is then not rewritten; the command exits 1).

Over step length x step duration (issue [recovery] item 2): ``crunner learn --timing`` fits the
2-D ``linear`` baseline (bilinear on the (k, ssp) grid, per branch), ``gp`` and ``nn``
(:func:`learning.generators.make_generator` with durations) on the timing folder
(``--timing-dir``, default ``optimization/data/timing``) and saves them to ``<models>/timing/``
(the shipped ones are ``learning/data/timing/``, replaced only when named). ``--evaluate``
adds the key ``timing``: the three on the 2-D held-out pairs (``learning/data/heldout_timing.npz``,
:mod:`learning.timing`; ``--recompute-heldout-timing`` re-solves them as a sweep, to
``out/learn/heldout_timing.npz`` unless ``--heldout-timing`` names the file), the acceptance
(GP worst cost increase <= 2 %, worst violation <= 5 %) and whether learning beats the baseline.
"""

from __future__ import annotations

import argparse

LEARNED = ("gp", "nn")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--evaluate", action="store_true",
                        help="evaluate the saved generators on the held-out step lengths instead of training")
    parser.add_argument("--recompute-heldout", action="store_true",
                        help="with --evaluate: re-optimize the held-out primitives and rewrite their cache")
    parser.add_argument("--loo", action="store_true",
                        help="leave-one-out on the library (model selection, no held-out set) instead of training")
    parser.add_argument("--gp-nu", type=float, default=1.5, choices=(0.5, 1.5, 2.5),
                        help="Matern smoothness of the GP")
    parser.add_argument("--library", default=None, help="primitive library (default: the shipped one)")
    parser.add_argument("--models", default=None,
                        help="model folder: training writes there (default out/learn), --evaluate reads there "
                             "(default: the shipped learning/data); the shipped models are replaced only when named")
    parser.add_argument("--heldout", default=None,
                        help="held-out cache: --evaluate reads it (default: the shipped learning/data/heldout.npz); "
                             "--recompute-heldout writes it (default out/learn/heldout.npz)")
    parser.add_argument("--timing", action="store_true",
                        help="train the 2-D generators over (step length, step duration) on --timing-dir instead")
    parser.add_argument("--timing-dir", default=None,
                        help="timing library folder (default: the shipped optimization/data/timing)")
    parser.add_argument("--heldout-timing", default=None,
                        help="2-D held-out cache: --evaluate reads it (default: the shipped "
                             "learning/data/heldout_timing.npz); --recompute-heldout-timing writes it "
                             "(default out/learn/heldout_timing.npz)")
    parser.add_argument("--recompute-heldout-timing", action="store_true",
                        help="with --evaluate: re-optimize the 2-D held-out pairs and rewrite their cache")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    from crunner_gym.sweep import add_arguments as add_sweep_arguments

    add_sweep_arguments(parser.add_argument_group("with --recompute-heldout: where the solves run"))


def run(args: argparse.Namespace) -> dict:
    from pathlib import Path

    from learning.evaluation import DATA_DIR, HELDOUT_PATH
    from crunner_gym.paths import PRIMITIVE_LIBRARY
    from crunner_gym.primitives.library import PrimitiveLibrary

    from crunner_gym.errors import InputError

    if (args.recompute_heldout or args.recompute_heldout_timing) and not args.evaluate:
        raise InputError("--recompute-heldout and --recompute-heldout-timing need --evaluate")
    if args.timing and args.evaluate:
        raise InputError("--timing trains the 2-D generators (with --loo: leaves one duration out); --evaluate "
                         "evaluates both; drop one")
    if args.loo and args.evaluate:
        raise SystemExit("--loo and --evaluate are two different evaluations; choose one")
    if (args.ray is not None or args.resume or args.workers is not None) and not (
            args.recompute_heldout or args.recompute_heldout_timing):
        raise InputError("--workers, --ray and --resume place the held-out solves: they need --recompute-heldout "
                         "or --recompute-heldout-timing")
    models = Path(args.models) if args.models else (DATA_DIR if args.evaluate else Path("out/learn"))
    if args.timing:
        return _leave_duration_out(args) if args.loo else _train_timing(args, models / "timing")
    library = PrimitiveLibrary(args.library or PRIMITIVE_LIBRARY)
    if args.evaluate:
        default_heldout = Path("out/learn/heldout.npz") if args.recompute_heldout else HELDOUT_PATH
        out = _evaluate(args, library, models, Path(args.heldout) if args.heldout else default_heldout)
        return {**out, "timing": _evaluate_timing(args, models / "timing")}
    if args.loo:
        return _leave_one_out(args, library)
    return _train(args, library, models)


def _kwargs(kind: str, args) -> dict:
    return {"nu": args.gp_nu} if kind == "gp" else {}


def _leave_one_out(args, library) -> dict:
    import time

    from tqdm import tqdm

    from crunner_gym.primitives.generators import choose_n_components
    from learning.dataset import PrimitiveDataset
    from learning.evaluation import leave_one_out
    from learning.generators import make_generator
    from optimization.ocp import WalkingOCP

    t0 = time.perf_counter()
    n = choose_n_components(PrimitiveDataset.from_library(library).x)
    ocp = WalkingOCP(library.robot_params, library.ocp_config)
    out = {"library": str(library.path), "gp_nu": args.gp_nu}
    for name, kind in tqdm((("interp", "linear"), *((k, k) for k in LEARNED)), desc="leave-one-out", unit="model",
                           disable=args.no_progress):
        out[name] = leave_one_out(lambda: make_generator(kind, n_components=n, **_kwargs(kind, args)), library, ocp)
    out["wall_s"] = time.perf_counter() - t0
    return out


def _train(args, library, models) -> dict:
    import time

    import numpy as np
    from tqdm import tqdm

    from crunner_gym.primitives.generators import choose_n_components
    from learning.dataset import PrimitiveDataset
    from learning.generators import make_generator

    data = PrimitiveDataset.from_library(library)
    n = choose_n_components(data.x)
    kinds = tqdm(LEARNED, desc="training", unit="model", disable=args.no_progress)
    out = {"library": str(library.path), "library_fingerprint": data.fingerprint,
           "n_entries": len(data.step_length_m), "n_params": int(data.x.shape[1]), "n_components": n,
           "breaks_m": data.breaks_m}
    scale = np.where(data.x.std(axis=0) > 1e-12, data.x.std(axis=0), 1.0)
    for kind in kinds:
        kinds.set_postfix_str(kind)
        t0 = time.perf_counter()
        gen = make_generator(kind, n_components=n, **_kwargs(kind, args)).fit(data.step_length_m, data.x,
                                                                               data.breaks_m)
        fit_s = time.perf_counter() - t0
        folder = gen.save(models / kind, info={"library_fingerprint": data.fingerprint})
        err = np.max(np.abs(gen.predict(data.step_length_m) - data.x) / scale)
        out[kind] = {"folder": str(folder), "fit_s": fit_s, "explained_variance": gen.explained_variance,
                     "train_max_err_std": float(err), "train_tol_std": gen.train_tol_std,
                     "size_bytes": gen.size_bytes(folder)}
    return out


def _evaluate(args, library, models, heldout_path) -> dict:
    import tempfile
    import time
    from pathlib import Path

    from crunner_gym.primitives.generators import choose_n_components
    from learning.dataset import PrimitiveDataset
    from learning.evaluation import StaleHeldOutError, evaluate, load_heldout, save_heldout, solve_heldout
    from crunner_gym.primitives.generators import load_generator
    from learning.generators import make_generator
    from optimization.ocp import WalkingOCP

    t0 = time.perf_counter()
    data = PrimitiveDataset.from_library(library)
    if args.recompute_heldout:
        from crunner_gym.sweep import options_from_args

        sweep_file = heldout_path.with_name(f"{heldout_path.stem}.sweep.json")
        solved = solve_heldout(library, progress=not args.no_progress, results=sweep_file,
                               sweep=options_from_args(args, progress=not args.no_progress))
        if solved["failed"]:
            return {"library": str(library.path), "heldout": str(heldout_path), "failed": solved["failed"],
                    "success": False, "note": f"held-out cache not rewritten; {sweep_file} keeps the finished "
                                              "solves: rerun with --resume"}
        save_heldout(solved, library, heldout_path)
        sweep_file.unlink(missing_ok=True)
    try:
        heldout = load_heldout(library, heldout_path)
    except StaleHeldOutError as exc:
        raise SystemExit(str(exc)) from None
    ocp = WalkingOCP(library.robot_params, library.ocp_config)
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for kind in LEARNED:
            gen = load_generator(models / kind)
            if gen.info.get("library_fingerprint") != data.fingerprint:
                raise SystemExit(f"{models / kind} was trained on another library; retrain with `crunner learn`")
            results[kind] = evaluate(gen, library, heldout, ocp, models / kind)
        n = choose_n_components(data.x)
        for name, breaks in (("interp", ()), ("interp_piecewise", data.breaks_m)):
            gen = make_generator("linear", n_components=n).fit(data.step_length_m, data.x, breaks)
            results[name] = evaluate(gen, library, heldout, ocp, gen.save(Path(tmp) / name))
    # issue 6: cost within 2 % of the optimum and no constraint violated by more than 5 % of its limit
    meets = {m: r["cost_increase_pct"] <= 2.0 and r["max_violation_pct"] <= 5.0 for m, r in results.items()}
    return {"library": str(library.path), "heldout": str(heldout_path), "breaks_m": data.breaks_m,
            "heldout_step_length_m": heldout["step_length_m"], "heldout_cost": heldout["cost"],
            "heldout_backoff": heldout["backoff"],
            **results, "meets_acceptance": meets, "accepted": any(meets[m] for m in LEARNED),
            **({"failed": []} if args.recompute_heldout else {}), "wall_s": time.perf_counter() - t0}


def _train_timing(args, folder) -> dict:
    """The 2-D generators fitted on the timing folder, saved to ``folder``/<kind>."""
    import time

    import numpy as np
    from tqdm import tqdm

    from crunner_gym.primitives.generators import KINDS
    from learning.generators import make_generator
    from learning.timing import TIMING_DIR, TimingDataset, timing_components

    data = TimingDataset.from_folder(args.timing_dir or TIMING_DIR)
    n = timing_components(data)
    out = {"timing_dir": str(args.timing_dir or TIMING_DIR), "timing_fingerprint": data.fingerprint,
           "n_entries": len(data.step_length_m), "durations_s": data.durations_s, "n_components": n,
           "breaks_m": data.breaks_m, "breaks_note": data.breaks_note}
    scale = np.where(data.x.std(axis=0) > 1e-12, data.x.std(axis=0), 1.0)
    kinds = tqdm(KINDS, desc="training 2-D", unit="model", disable=args.no_progress)
    for kind in kinds:
        kinds.set_postfix_str(kind)
        t0 = time.perf_counter()
        gen = make_generator(kind, n_components=n, **_kwargs(kind, args)).fit(
            data.step_length_m, data.x, data.breaks_m, ssp_s=data.ssp_s)
        fit_s = time.perf_counter() - t0
        saved = gen.save(folder / kind, info={"timing_fingerprint": data.fingerprint})
        err = np.max(np.abs(gen.predict(data.step_length_m, data.ssp_s) - data.x) / scale)
        out[kind] = {"folder": str(saved), "fit_s": fit_s, "explained_variance": gen.explained_variance,
                     "train_max_err_std": float(err), "train_tol_std": gen.train_tol_std,
                     "size_bytes": gen.size_bytes(saved)}
    return out


def _evaluate_timing(args, folder) -> dict:
    """The 2-D generators in ``folder`` on the 2-D held-out pairs (recomputed first with
    --recompute-heldout-timing), the acceptance and the comparison with the baseline."""
    from pathlib import Path

    from crunner_gym.errors import InputError
    from crunner_gym.primitives.generators import KINDS, load_generator
    from crunner_gym.sweep import options_from_args
    from learning.timing import (HELDOUT_TIMING_PATH, TIMING_DIR, TimingDataset, evaluate_timing, heldout_pairs,
                                 load_heldout_timing, save_heldout_timing, solve_heldout_timing)

    data = TimingDataset.from_folder(args.timing_dir or TIMING_DIR)
    path = Path(args.heldout_timing) if args.heldout_timing else (
        Path("out/learn/heldout_timing.npz") if args.recompute_heldout_timing else HELDOUT_TIMING_PATH)
    gens = {kind: load_generator(folder / kind) for kind in KINDS}
    for kind, gen in gens.items():
        if gen.info.get("timing_fingerprint") != data.fingerprint:
            raise InputError(f"{folder / kind} was trained on another timing folder; retrain with "
                             f"`crunner learn --timing`")
    if args.recompute_heldout_timing:
        sweep_file = path.with_name(f"{path.stem}.sweep.json")
        solved = solve_heldout_timing(data, gens["linear"], heldout_pairs(data), progress=not args.no_progress,
                                      sweep=options_from_args(args, progress=not args.no_progress),
                                      results=sweep_file)
        if solved["failed"]:
            return {"heldout": str(path), "failed": solved["failed"], "success": False,
                    "note": f"2-D held-out cache not rewritten; {sweep_file} keeps the finished solves: rerun "
                            f"with --resume"}
        save_heldout_timing(solved, data, path)
        sweep_file.unlink(missing_ok=True)
    heldout = load_heldout_timing(data, path)
    results = {kind: evaluate_timing(gen, data, heldout, folder / kind) for kind, gen in gens.items()}
    meets = {m: r["cost_increase_pct"] <= 2.0 and r["max_violation_pct"] <= 5.0 for m, r in results.items()}
    base = results["linear"]
    beats = {m: results[m]["cost_increase_pct"] < base["cost_increase_pct"]
             and results[m]["max_violation_pct"] < base["max_violation_pct"] for m in ("gp", "nn")}
    return {"timing_dir": str(args.timing_dir or TIMING_DIR), "heldout": str(path), "n_pairs": len(heldout["cost"]),
            "heldout_step_length_m": heldout["step_length_m"], "heldout_ssp_s": heldout["ssp_s"],
            "heldout_solve_time_s": heldout["solve_time_s"], "breaks_m": data.breaks_m,
            "breaks_note": data.breaks_note, **results, "meets_acceptance": meets, "accepted": meets["gp"],
            "beats_baseline": beats}


def _leave_duration_out(args) -> dict:
    """``--timing --loo``: every interior duration's entries predicted by the three 2-D models
    fitted on the other durations (:func:`learning.timing.leave_duration_out`)."""
    import tempfile
    import time
    from pathlib import Path

    from crunner_gym.primitives.generators import KINDS
    from learning.generators import make_generator
    from learning.timing import TIMING_DIR, TimingDataset, leave_duration_out, timing_components

    t0 = time.perf_counter()
    data = TimingDataset.from_folder(args.timing_dir or TIMING_DIR)
    n = timing_components(data)
    out = {"timing_dir": str(args.timing_dir or TIMING_DIR), "durations_s": data.durations_s,
           "breaks_note": data.breaks_note}
    with tempfile.TemporaryDirectory() as tmp:
        for s in data.durations_s[1:-1]:
            out[f"{s:.2f}"] = {kind: leave_duration_out(
                lambda kind=kind: make_generator(kind, n_components=n, **_kwargs(kind, args)), data, s,
                Path(tmp) / f"{kind}_{s:.2f}") for kind in KINDS}
    out["wall_s"] = time.perf_counter() - t0
    return out
