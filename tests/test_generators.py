"""Learned generators on a smooth synthetic family of parameter vectors."""

import numpy as np
import pytest

from crunner_gym.primitives.generators import CorruptModelError, Generator, OutOfRangeError, make_generator


def _family(k):
    """A smooth, correlated parameter family like the primitives' (p = 40 parameters of k)."""
    j = np.arange(40)
    k = np.atleast_1d(k)[:, None]
    return np.sin(2.0 * k + 0.1 * j) + 0.5 * k ** 2 * np.cos(0.3 * j) + 0.01 * j


K_TRAIN = np.linspace(0.0, 0.4, 9)


@pytest.mark.parametrize("kind,kwargs,tol", [("interp", {}, 1e-12), ("gp", {}, 1e-3), ("nn", {"epochs": 1500}, 2e-2)])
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
    loaded = Generator.load(folder)
    np.testing.assert_array_equal(loaded.predict(k_test), pred)     # exact round trip
    assert loaded.predict(0.2).shape == (40,)
    assert gen.size_bytes(folder) > 0


def test_out_of_range_and_bad_input():
    gen = make_generator("interp").fit(K_TRAIN, _family(K_TRAIN))
    with pytest.raises(OutOfRangeError, match="outside the trained range"):
        gen.predict(0.5)
    with pytest.raises(OutOfRangeError):
        gen.predict(np.nan)
    with pytest.raises(ValueError, match="unknown generator kind"):
        make_generator("svm")
    with pytest.raises(ValueError, match="must be finite"):
        make_generator("gp").fit(K_TRAIN, np.full((9, 3), np.inf))


def test_corrupt_folder_is_reported(tmp_path):
    gen = make_generator("interp").fit(K_TRAIN, _family(K_TRAIN))
    folder = gen.save(tmp_path / "g")
    (folder / "arrays.npz").write_bytes(b"not an npz")
    with pytest.raises(CorruptModelError, match="cannot read generator"):
        Generator.load(folder)
    with pytest.raises(CorruptModelError):
        Generator.load(tmp_path / "missing")


def _two_branches(k):
    """The family with a jump at k = 0.2: another branch above it."""
    return _family(k) + np.where(np.atleast_1d(k) > 0.2, 1.0, 0.0)[:, None]


@pytest.mark.parametrize("kind,kwargs", [("interp", {}), ("gp", {}), ("nn", {"epochs": 1500})])
def test_pieces_between_breaks_do_not_mix_branches(tmp_path, kind, kwargs):
    k_train = np.linspace(0.0, 0.4, 17)                        # 0.025 m spacing, a jump between 0.2 and 0.225
    P = _two_branches(k_train)
    gen = make_generator(kind, n_components=5, **kwargs).fit(k_train, P, breaks_m=[0.2125])
    for k in (0.2, 0.2125, 0.225):
        np.testing.assert_allclose(gen.predict(k), _two_branches(k)[0] if k != 0.2125 else _family(k)[0],
                                   atol=0.05)                  # at the break: the piece below, extrapolated
    plain = make_generator(kind, n_components=5, **kwargs).fit(k_train, P)
    assert np.max(np.abs(plain.predict(0.2125) - _family(0.2125)[0])) > 0.2   # one model smears the jump
    loaded = Generator.load(gen.save(tmp_path / kind))
    np.testing.assert_array_equal(loaded.breaks_m, [0.2125])
    np.testing.assert_array_equal(loaded.predict(k_train), gen.predict(k_train))


def test_a_piece_needs_two_training_points():
    with pytest.raises(ValueError, match="needs two training points"):
        make_generator("interp").fit(K_TRAIN, _family(K_TRAIN), breaks_m=[0.01])


def test_find_breaks_finds_the_jump_and_nothing_in_a_smooth_family():
    from optimization.library import find_breaks

    k = np.linspace(0.0, 0.4, 17)
    np.testing.assert_allclose(find_breaks(k, _two_branches(k)), [0.2125])
    assert find_breaks(k, _family(k)).size == 0
