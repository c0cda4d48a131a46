"""Learned generators on a smooth synthetic family of parameter vectors."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from crunner_gym.primitives.generators import CorruptModelError, OutOfRangeError, load_generator
from crunner_gym.primitives.generators.files import K_LAYOUT
from crunner_gym.primitives.generators.gp import GpGenerator
from crunner_gym.primitives.generators.nn import NnGenerator
from learning.generators import make_generator

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "learning" / "data"


def _family(k):
    """A smooth, correlated parameter family like the primitives' (p = 40 parameters of k)."""
    j = np.arange(40)
    k = np.atleast_1d(k)[:, None]
    return np.sin(2.0 * k + 0.1 * j) + 0.5 * k ** 2 * np.cos(0.3 * j) + 0.01 * j


K_TRAIN = np.linspace(0.0, 0.4, 9)


@pytest.mark.parametrize("kind,kwargs,tol", [("linear", {}, 1e-12), ("gp", {}, 1e-3), ("nn", {"epochs": 1500}, 2e-2)])
def test_fit_reproduces_training_points_and_round_trips(tmp_path, kind, kwargs, tol):
    gen = make_generator(kind, n_components=5, **kwargs).fit(K_TRAIN, _family(K_TRAIN))
    P_train = _family(K_TRAIN)
    err = np.max(np.abs(gen.predict(K_TRAIN) - P_train)) / np.max(np.abs(P_train))
    assert err < tol + 1e-6   # PCA truncation error included
    assert gen.explained_variance > 0.999
    k_test = np.array([0.025, 0.175, 0.33])
    pred = gen.predict(k_test)
    assert np.max(np.abs(pred - _family(k_test))) < 0.05
    folder = gen.save(tmp_path / kind)
    loaded = load_generator(folder)
    np.testing.assert_array_equal(loaded.predict(k_test), pred)     # exact round trip
    assert loaded.predict(0.2).shape == (40,)
    assert gen.size_bytes(folder) > 0


def test_out_of_range_and_bad_input():
    gen = make_generator("linear").fit(K_TRAIN, _family(K_TRAIN))
    with pytest.raises(OutOfRangeError, match="outside the trained range"):
        gen.predict(0.5)
    with pytest.raises(OutOfRangeError):
        gen.predict(np.nan)
    with pytest.raises(ValueError, match="unknown generator kind"):
        make_generator("svm")
    with pytest.raises(ValueError, match="must be finite"):
        make_generator("gp").fit(K_TRAIN, np.full((9, 3), np.inf))


def test_corrupt_folder_is_reported(tmp_path):
    gen = make_generator("linear").fit(K_TRAIN, _family(K_TRAIN))
    folder = gen.save(tmp_path / "g")
    (folder / "arrays.npz").write_bytes(b"not an npz")
    with pytest.raises(CorruptModelError, match="arrays.npz: not a readable generator"):
        load_generator(folder)
    with pytest.raises(CorruptModelError):
        load_generator(tmp_path / "missing")


def _two_branches(k):
    """The family with a jump at k = 0.2: another branch above it."""
    return _family(k) + np.where(np.atleast_1d(k) > 0.2, 1.0, 0.0)[:, None]


@pytest.mark.parametrize("kind,kwargs", [("linear", {}), ("gp", {}), ("nn", {"epochs": 1500})])
def test_pieces_between_breaks_do_not_mix_branches(tmp_path, kind, kwargs):
    k_train = np.linspace(0.0, 0.4, 17)                        # 0.025 m spacing, a jump between 0.2 and 0.225
    P = _two_branches(k_train)
    gen = make_generator(kind, n_components=5, **kwargs).fit(k_train, P, breaks_m=[0.2125])
    for k in (0.2, 0.2125, 0.225):
        np.testing.assert_allclose(gen.predict(k), _two_branches(k)[0] if k != 0.2125 else _family(k)[0],
                                   atol=0.05)                  # at the break: the piece below, extrapolated
    plain = make_generator(kind, n_components=5, **kwargs).fit(k_train, P)
    assert np.max(np.abs(plain.predict(0.2125) - _family(0.2125)[0])) > 0.2   # one model smears the jump
    loaded = load_generator(gen.save(tmp_path / kind))
    np.testing.assert_array_equal(loaded.breaks_m, [[0.2125]])
    np.testing.assert_array_equal(loaded.predict(k_train), gen.predict(k_train))


def test_a_piece_needs_two_training_points():
    with pytest.raises(ValueError, match="needs two training points"):
        make_generator("linear").fit(K_TRAIN, _family(K_TRAIN), breaks_m=[0.01])


def test_find_breaks_finds_the_jump_and_nothing_in_a_smooth_family():
    from optimization.library import find_breaks

    k = np.linspace(0.0, 0.4, 17)
    np.testing.assert_allclose(find_breaks(k, _two_branches(k)), [0.2125])
    assert find_breaks(k, _family(k)).size == 0


@pytest.mark.parametrize("kind,kwargs", [("gp", {"nu": 0.5}), ("gp", {"nu": 1.5}), ("gp", {"nu": 2.5}),
                                         ("nn", {"hidden": 32, "epochs": 200}),
                                         ("nn", {"hidden": 32, "epochs": 200, "lbfgs_weight_decay": 1e-5})])
def test_numpy_prediction_equals_sklearn_and_torch(tmp_path, kind, kwargs):
    """The runtime's NumPy GP / network reproduce scikit-learn's / torch's own predict, per piece
    and between them, and a reloaded model (NumPy arrays only, no weights.pt) predicts the same."""
    k_train = np.linspace(0.0, 0.4, 17)
    gen = make_generator(kind, n_components=5, **kwargs).fit(k_train, _two_branches(k_train), breaks_m=[0.2125])
    k = np.linspace(0.0, 0.4, 200)
    reference = gen.predict_fitted(k)            # through GaussianProcessRegressor.predict / the torch net
    np.testing.assert_allclose(gen.predict(k), reference, rtol=0, atol=1e-10)
    folder = gen.save(tmp_path / kind)
    assert sorted(f.name for f in folder.iterdir()) == ["arrays.npz", "meta.json"]
    assert json.loads((folder / "meta.json").read_text())["format_version"] == K_LAYOUT.version
    loaded = load_generator(folder)
    assert type(loaded) is {"gp": GpGenerator, "nn": NnGenerator}[kind]
    if kind == "nn":                             # a training setting, kept in meta.json
        assert loaded.lbfgs_weight_decay == kwargs.get("lbfgs_weight_decay", 0.0)
    np.testing.assert_array_equal(loaded.predict(k), gen.predict(k))
    np.testing.assert_allclose(loaded.predict(k), reference, rtol=0, atol=1e-10)
    with pytest.raises(NotImplementedError, match="learning.generators"):   # the runtime class only predicts
        loaded.fit(k_train, _family(k_train))


@pytest.fixture(scope="module")
def saved_gp(tmp_path_factory):
    return make_generator("gp", n_components=5).fit(K_TRAIN, _family(K_TRAIN)).save(tmp_path_factory.mktemp("gp"))


def _copy(src: Path, dst: Path) -> Path:
    dst.mkdir()
    for f in src.iterdir():
        (dst / f.name).write_bytes(f.read_bytes())
    return dst


@pytest.mark.parametrize("keep", [0, 0.01, 0.5, 0.99])
def test_truncated_arrays_raise_corrupt_model_error_naming_the_file(tmp_path, saved_gp, keep):
    folder = _copy(saved_gp, tmp_path / "g")
    data = (folder / "arrays.npz").read_bytes()
    (folder / "arrays.npz").write_bytes(data[:int(keep * len(data))])
    with pytest.raises(CorruptModelError, match="not a readable generator.s arrays") as err:
        load_generator(folder)
    assert str(folder / "arrays.npz") in str(err.value)


@pytest.mark.parametrize("edit", [
    lambda m: [m],                                         # a JSON list
    lambda m: "gp",                                        # a string
    lambda m: None,
    lambda m: {k: v for k, v in m.items() if k != "n_params"},
    lambda m: {k: v for k, v in m.items() if k != "nu"},
    lambda m: {**m, "n_components": "five"},
    lambda m: {**m, "n_params": 41},
    lambda m: {**m, "nu": 3.0},
    lambda m: {**m, "info": [1, 2]},
    lambda m: {**m, "kind": ["gp"]},
    lambda m: {**m, "format_version": 3},
])
def test_malformed_meta_raises_corrupt_model_error_naming_the_folder(tmp_path, saved_gp, edit):
    folder = _copy(saved_gp, tmp_path / "g")
    meta = json.loads((folder / "meta.json").read_text())
    (folder / "meta.json").write_text(json.dumps(edit(meta)))
    with pytest.raises(CorruptModelError) as err:
        load_generator(folder)
    assert str(folder) in str(err.value)


@pytest.mark.parametrize("edit", [
    lambda a: {k: v for k, v in a.items() if k != "gp_alpha_0"},
    lambda a: {**a, "gp_alpha_0": a["gp_alpha_0"][:-1]},
    lambda a: {**a, "gp_k_train_0": a["gp_k_train_0"] + 1.0},
    lambda a: {**a, "pca_basis": a["pca_basis"][:, :-1]},
    lambda a: {**a, "k_train": a["k_train"][::-1]},
    lambda a: {**a, "gp_y_std_0": np.array(["x"] * len(a["gp_y_std_0"]))},
    lambda a: {**a, "gp_length_scale_0": np.float64(np.nan)},
])
def test_inconsistent_arrays_raise_corrupt_model_error_naming_the_file(tmp_path, saved_gp, edit):
    folder = _copy(saved_gp, tmp_path / "g")
    with np.load(folder / "arrays.npz") as z:
        arrays = {k: z[k] for k in z.files}
    np.savez(folder / "arrays.npz", **edit(arrays))
    with pytest.raises(CorruptModelError) as err:
        load_generator(folder)
    assert str(folder / "arrays.npz") in str(err.value)


def test_shipped_models_load_and_predict_without_sklearn_or_torch():
    """The runtime module and the shipped gp/nn folders: any import of sklearn or torch fails."""
    code = f"""
import sys
sys.modules["sklearn"] = None
sys.modules["torch"] = None
import numpy as np
from crunner_gym.primitives.generators import load_generator
for kind in ("gp", "nn"):
    gen = load_generator({str(SHIPPED)!r} + "/" + kind)
    lo, hi = gen.k_range()
    P = gen.predict(np.linspace(lo, hi, 50))
    assert P.shape == (50, gen.P_train.shape[1]) and np.all(np.isfinite(P)), kind
    assert gen.predict(0.5 * (lo + hi)).shape == (gen.P_train.shape[1],)
assert sys.modules["sklearn"] is None and sys.modules["torch"] is None
print("ok")
"""
    res = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip().endswith("ok")


def test_find_breaks_never_leaves_an_entry_alone():
    """Two neighbouring jumps (the 2-D library's 0.75 s file near its frontier) give one break,
    the steeper: every piece keeps two entries, so the per-branch source can be built."""
    from optimization.library import find_breaks

    k = np.linspace(0.0, 0.4, 17)
    x = _family(k) + np.where(k > 0.2, 1.0, 0.0)[:, None] + np.where(k > 0.225, 2.0, 0.0)[:, None]
    np.testing.assert_allclose(find_breaks(k, x), [0.2375])                  # the jump of 2, not the one of 1
    make_generator("linear", n_components=5).fit(k, x, breaks_m=find_breaks(k, x))


@pytest.mark.parametrize("inputs,kind", [("k", "gp"), ("k", "nn"), ("k_ssp", "linear"), ("k_ssp", "gp"),
                                         ("k_ssp", "nn")])
def test_shipped_folders_predict_what_the_separate_1d_and_2d_classes_predicted(inputs, kind):
    """The one generator family reads both shipped layouts (over k: learning/data/{gp,nn}; over
    (k, ssp): learning/data/timing/{linear,gp,nn}) and predicts what the former
    ``Generator`` / ``TimingGenerator`` classes predicted on the same inputs (stored in
    tests/data/shipped_generator_predictions.npz), to 1e-9 relative: the GP's kernel algebra runs
    in BLAS, whose last bits differ between numpy / scipy builds (3e-10 seen)."""
    with np.load(ROOT / "tests" / "data" / "shipped_generator_predictions.npz") as z:
        ref = {name.split("/")[2]: z[name] for name in z.files if name.startswith(f"{inputs}/{kind}/")}
    gen = load_generator(SHIPPED / ("timing" if inputs == "k_ssp" else "") / kind)
    assert gen.n_inputs == (2 if inputs == "k_ssp" else 1)
    np.testing.assert_allclose(gen.predict(ref["k_m"], ref.get("ssp_s")), ref["x"], rtol=1e-9, atol=1e-12)
