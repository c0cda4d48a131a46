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
(``--gp-nu`` compares GP kernels, ``--nn-lbfgs-weight-decay`` the network's weight penalty).

``--recompute-heldout`` is a sweep (:mod:`crunner_gym.sweep`), one job per held-out step and
warm start: ``--workers`` local processes (default 2), or ``--ray ADDRESS`` on a Ray
cluster, each worker building the OCP once; every solve goes into ``<cache stem>.sweep.json``
beside the cache as it finishes, ``--resume`` goes on from there after an interruption, and the
file is removed once the cache is written. A solve that fails twice is listed in ``failed``
(the cache is then not rewritten; the command exits 1).

Over step length x step duration, the same code path on the 2-D library: ``crunner learn --timing`` fits the
2-D ``linear`` baseline (bilinear on the (k, ssp) grid, per branch), ``gp`` and ``nn``
(:func:`learning.generators.make_generator` with durations) on the timing folder
(``--timing-dir``, default ``optimization/data/timing``) and saves them to ``<models>/timing/``
(the shipped ones are ``learning/data/timing/``, replaced only when named). ``--evaluate``
adds the key ``timing``: the three on the 2-D held-out pairs (``learning/data/heldout_timing.npz``,
:mod:`learning.evaluation`; ``--recompute-heldout-timing`` re-solves them as a sweep, to
``out/learn/heldout_timing.npz`` unless ``--heldout-timing`` names the file), the acceptance
(GP worst cost increase <= 2 %, worst violation <= 5 %) and whether learning beats the baseline.

``--evaluate --correct`` adds, per library, each learned model and the per-branch baseline
with its predictions corrected by a few SQP steps of the OCP (:mod:`learning.correction`;
keys ``gp+sqp``, ``nn+sqp`` and ``interp_piecewise+sqp`` / ``linear+sqp``, with the time per
new primitive); every library's ``table`` lists each model's worst and median cost increase,
worst violation and time per new primitive (the prediction alone, or prediction and correction).
"""

from __future__ import annotations

import argparse

LEARNED = ("gp", "nn")
CORRECTED = "+sqp"      # the key suffix of a model's corrected predictions (--correct)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--evaluate", action="store_true",
                        help="evaluate the saved generators on the held-out step lengths instead of training")
    parser.add_argument("--recompute-heldout", action="store_true",
                        help="with --evaluate: re-optimize the held-out primitives and rewrite their cache")
    parser.add_argument("--loo", action="store_true",
                        help="leave-one-out on the library (model selection, no held-out set) instead of training")
    parser.add_argument("--gp-nu", type=float, default=1.5, choices=(0.5, 1.5, 2.5),
                        help="Matern smoothness of the GP")
    parser.add_argument("--nn-lbfgs-weight-decay", type=float, default=None,
                        help="the network's weight penalty in its L-BFGS phase, x the sum of the squared "
                             "weights (default 0: the plain error, the shipped recipe)")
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
    parser.add_argument("--correct", action="store_true",
                        help="with --evaluate: also each model corrected by a few SQP steps of the OCP "
                             "(learning.correction; seconds per held-out target)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    from crunner_gym.sweep import add_arguments as add_sweep_arguments

    add_sweep_arguments(parser.add_argument_group("with --recompute-heldout: where the solves run"))


def run(args: argparse.Namespace) -> dict:
    from pathlib import Path

    from crunner_gym.errors import InputError
    from crunner_gym.paths import LEARNING_DATA

    if (args.recompute_heldout or args.recompute_heldout_timing) and not args.evaluate:
        raise InputError("--recompute-heldout and --recompute-heldout-timing need --evaluate")
    if args.timing and args.evaluate:
        raise InputError("--timing trains the 2-D generators (with --loo: leaves one duration out); --evaluate "
                         "evaluates both; drop one")
    if args.correct and not args.evaluate:
        raise InputError("--correct corrects the held-out predictions: it needs --evaluate")
    if args.loo and args.evaluate:
        raise SystemExit("--loo and --evaluate are two different evaluations; choose one")
    if (args.ray is not None or args.resume or args.workers is not None) and not (
            args.recompute_heldout or args.recompute_heldout_timing):
        raise InputError("--workers, --ray and --resume place the held-out solves: they need --recompute-heldout "
                         "or --recompute-heldout-timing")
    models = Path(args.models) if args.models else (LEARNING_DATA if args.evaluate else Path("out/learn"))
    if args.evaluate:
        return {**_evaluate(args, _Library.one_d(args, models)), "timing": _evaluate(args, _Library.two_d(args, models))}
    lib = _Library.two_d(args, models) if args.timing else _Library.one_d(args, models)
    return _model_selection(args, lib) if args.loo else _train(args, lib)


class _Library:
    """What ``crunner learn`` does per library, one code path: the 1-D library (over k; models in
    ``<models>/<kind>``) or the 2-D one (over (k, ssp); ``<models>/timing/<kind>``), their
    arguments, the kinds trained and evaluated, and the output keys each has kept."""

    def __init__(self, path, name: str, folder, trained: tuple, heldout, recompute: bool, recompute_flag: str):
        from crunner_gym.errors import InputError
        from learning.dataset import PrimitiveDataset

        self.path, self.name, self.folder, self.trained = path, name, folder, trained
        self.data = PrimitiveDataset.from_library(path)
        if self.name == "timing_dir" and not self.data.over_durations:
            raise InputError(f"{path}: a 2-D library folder needs two ssp_*.npz files or more")
        self.heldout, self.recompute, self.recompute_flag = heldout, recompute, recompute_flag
        self.fingerprint_key = "timing_fingerprint" if self.data.over_durations else "library_fingerprint"

    @classmethod
    def one_d(cls, args, models):
        from pathlib import Path

        from crunner_gym.paths import HELDOUT, PRIMITIVE_LIBRARY

        heldout = Path(args.heldout) if args.heldout else (
            Path("out/learn/heldout.npz") if args.recompute_heldout else HELDOUT)
        return cls(args.library or PRIMITIVE_LIBRARY, "library", models, LEARNED, heldout, args.recompute_heldout,
                   "--recompute-heldout")

    @classmethod
    def two_d(cls, args, models):
        from pathlib import Path

        from crunner_gym.paths import HELDOUT_2D, PRIMITIVE_LIBRARY_2D
        from crunner_gym.primitives.generators import KINDS

        heldout = Path(args.heldout_timing) if args.heldout_timing else (
            Path("out/learn/heldout_timing.npz") if args.recompute_heldout_timing else HELDOUT_2D)
        return cls(args.timing_dir or PRIMITIVE_LIBRARY_2D, "timing_dir", models / "timing", KINDS, heldout,
                   args.recompute_heldout_timing, "--recompute-heldout-timing")

    @property
    def breaks_m(self):
        """The breaks as reported: over k alone a list of step lengths, else the curves."""
        return self.data.breaks_m if self.data.over_durations else self.data.breaks_m[:, 0]

    def make(self, kind: str, args):
        from learning.generators import make_generator

        return make_generator(kind, n_components=self.data.n_components(), **_kwargs(kind, args))


def _kwargs(kind: str, args) -> dict:
    if kind == "gp":
        return {"nu": args.gp_nu}
    if kind == "nn" and args.nn_lbfgs_weight_decay is not None:
        return {"lbfgs_weight_decay": args.nn_lbfgs_weight_decay}
    return {}


def _train(args, lib: _Library) -> dict:
    """The generators of ``lib.trained`` fitted on the library, saved to ``lib.folder``/<kind>."""
    import time

    import numpy as np
    from tqdm import tqdm

    data = lib.data
    out = {lib.name: str(lib.path), lib.fingerprint_key: data.fingerprint, "n_entries": len(data.step_length_m),
           **({"durations_s": data.durations_s} if data.over_durations else {"n_params": int(data.x.shape[1])}),
           "n_components": data.n_components(), "breaks_m": lib.breaks_m,
           **({"breaks_note": data.breaks_note} if data.over_durations else {})}
    scale = np.where(data.x.std(axis=0) > 1e-12, data.x.std(axis=0), 1.0)
    kinds = tqdm(lib.trained, desc="training", unit="model", disable=args.no_progress)
    for kind in kinds:
        kinds.set_postfix_str(kind)
        t0 = time.perf_counter()
        gen = lib.make(kind, args).fit(**data.fit_kwargs())
        fit_s = time.perf_counter() - t0
        saved = gen.save(lib.folder / kind, info={lib.fingerprint_key: data.fingerprint})
        err = np.max(np.abs(gen.predict(data.step_length_m, data.ssp_or_none(data.ssp_s)) - data.x) / scale)
        out[kind] = {"folder": str(saved), "fit_s": fit_s, "explained_variance": gen.explained_variance,
                     "train_max_err_std": float(err), "train_tol_std": gen.train_tol_std,
                     "size_bytes": gen.size_bytes(saved)}
    return out


def _evaluate(args, lib: _Library) -> dict:
    """The saved generators of ``lib`` (and, over k alone, the ``linear`` baseline fitted across
    the whole library, ``interp``, and between its breaks, ``interp_piecewise``) on the held-out
    optima (recomputed first with the library's --recompute flag), and the acceptance: worst
    cost increase <= 2 % and worst violation <= 5 % of a limit."""
    import tempfile
    import time
    from pathlib import Path

    from crunner_gym.errors import InputError
    from crunner_gym.primitives.generators import load_generator
    from crunner_gym.sweep import options_from_args
    from learning.correction import evaluate_corrected
    from learning.evaluation import evaluate, load_heldout, save_heldout, solve_heldout

    t0 = time.perf_counter()
    data, path = lib.data, lib.heldout
    gens = {kind: load_generator(lib.folder / kind) for kind in lib.trained}
    for kind, gen in gens.items():
        if gen.info.get(lib.fingerprint_key) != data.fingerprint:
            raise InputError(f"{lib.folder / kind} was trained on another library; retrain with "
                             f"`crunner learn{' --timing' if data.over_durations else ''}`")
    if lib.recompute:
        sweep_file = path.with_name(f"{path.stem}.sweep.json")
        solved = solve_heldout(data, gens.get("linear"), progress=not args.no_progress, results=sweep_file,
                               sweep=options_from_args(args, progress=not args.no_progress))
        if solved["failed"]:
            return {**({} if data.over_durations else {lib.name: str(lib.path)}), "heldout": str(path),
                    "failed": solved["failed"], "success": False,
                    "note": f"held-out cache not rewritten; {sweep_file} keeps the finished solves: rerun with --resume"}
        save_heldout(solved, data, path)
        sweep_file.unlink(missing_ok=True)
    heldout = load_heldout(data, path)
    results = {kind: evaluate(gen, data, heldout, lib.folder / kind) for kind, gen in gens.items()}
    if not data.over_durations:
        with tempfile.TemporaryDirectory() as tmp:
            for name, breaks in (("interp", None), ("interp_piecewise", data.breaks_m)):
                gen = lib.make("linear", args).fit(**{**data.fit_kwargs(), "breaks_m": breaks})
                gens[name] = gen
                results[name] = evaluate(gen, data, heldout, gen.save(Path(tmp) / name))
    if args.correct:           # the learned models and the per-branch baseline, corrected
        for name in (*LEARNED, "linear" if data.over_durations else "interp_piecewise"):
            results[f"{name}{CORRECTED}"] = evaluate_corrected(gens[name], data, heldout)
    meets = {m: r["cost_increase_pct"] <= 2.0 and r["max_violation_pct"] <= 5.0 for m, r in results.items()}
    table = [{"model": m, "cost_increase_pct": r["cost_increase_pct"],
              "cost_increase_pct_median": r["cost_increase_pct_median"], "max_violation_pct": r["max_violation_pct"],
              "time_per_primitive_ms": r.get("time_per_primitive_ms", r.get("predict_ms")), "meets": meets[m]}
             for m, r in results.items()]
    if data.over_durations:
        beats = {}      # each learned model against the baseline, both raw or both corrected
        for m in (m for m in results if _kind_of(m) in LEARNED):
            base = results["linear" + m[len(_kind_of(m)):]]
            beats[m] = (results[m]["cost_increase_pct"] < base["cost_increase_pct"]
                        and results[m]["max_violation_pct"] < base["max_violation_pct"])
        return {lib.name: str(lib.path), "heldout": str(path), "n_pairs": len(heldout["cost"]),
                "heldout_step_length_m": heldout["step_length_m"], "heldout_ssp_s": heldout["ssp_s"],
                "heldout_solve_time_s": heldout["solve_time_s"], "breaks_m": lib.breaks_m,
                "breaks_note": data.breaks_note, **results, "meets_acceptance": meets, "accepted": meets["gp"],
                "beats_baseline": beats, "table": table,
                "accepted_learned": any(meets[m] for m in meets if _kind_of(m) in LEARNED)}
    return {lib.name: str(lib.path), "heldout": str(path), "breaks_m": lib.breaks_m,
            "heldout_step_length_m": heldout["step_length_m"], "heldout_cost": heldout["cost"],
            "heldout_backoff": heldout["backoff"],
            **results, "meets_acceptance": meets, "accepted": any(meets[m] for m in LEARNED), "table": table,
            **({"failed": []} if lib.recompute else {}), "wall_s": time.perf_counter() - t0}


def _kind_of(model: str) -> str:
    """The generator kind of an evaluated model's key (``gp``, ``gp+sqp`` -> ``gp``)."""
    return model.split("+")[0]


def _model_selection(args, lib: _Library) -> dict:
    """``--loo``: over k alone every interior entry left out (:func:`learning.evaluation.leave_one_out`,
    the ``linear`` baseline as ``interp``, ``--gp-nu`` for the GP); with ``--timing`` every interior
    duration's entries predicted by the generators fitted on the other durations
    (:func:`learning.evaluation.leave_duration_out`)."""
    import tempfile
    import time
    from pathlib import Path

    from tqdm import tqdm

    from crunner_gym.primitives.generators import KINDS
    from learning.evaluation import leave_duration_out, leave_one_out

    t0 = time.perf_counter()
    data = lib.data
    if not data.over_durations:
        out = {lib.name: str(lib.path), "gp_nu": args.gp_nu}
        for kind in tqdm(KINDS, desc="leave-one-out", unit="model", disable=args.no_progress):
            out["interp" if kind == "linear" else kind] = leave_one_out(lambda: lib.make(kind, args), data)
    else:
        out = {lib.name: str(lib.path), "durations_s": data.durations_s, "breaks_note": data.breaks_note}
        with tempfile.TemporaryDirectory() as tmp:
            for s in data.durations_s[1:-1]:
                out[f"{s:.2f}"] = {kind: leave_duration_out(lambda kind=kind: lib.make(kind, args), data, s,
                                                            Path(tmp) / f"{kind}_{s:.2f}") for kind in KINDS}
    out["wall_s"] = time.perf_counter() - t0
    return out
