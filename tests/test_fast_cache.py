"""The compiled kernels' cache is dropped when any source of the package changes."""

from crunner_gym.fast import SOURCES_STAMP, drop_stale_kernels


def _package(tmp_path):
    pkg = tmp_path / "fast"
    (pkg / "__pycache__").mkdir(parents=True)
    (pkg / "a.py").write_text("x = 1\n")
    (pkg / "b.py").write_text("y = 2\n")
    return pkg


def _caches(pkg):
    for name in ("a.f-1.py311.nbi", "a.f-1.py311.1.nbc", "b.g-3.py311.nbi"):
        (pkg / "__pycache__" / name).write_bytes(b"compiled")


def test_an_edit_in_any_module_drops_every_cached_kernel(tmp_path):
    pkg = _package(tmp_path)
    _caches(pkg)
    assert drop_stale_kernels(pkg)          # no stamp yet: the caches are of unknown sources
    assert (pkg / "__pycache__" / SOURCES_STAMP).exists()
    _caches(pkg)
    assert not drop_stale_kernels(pkg)      # the same sources: kept
    assert len(list((pkg / "__pycache__").glob("*.nb[ic]"))) == 3
    (pkg / "b.py").write_text("y = 3\n")    # the callee's module changes, not the caller's
    assert drop_stale_kernels(pkg)
    assert not list((pkg / "__pycache__").glob("*.nb[ic]"))
    assert not list((pkg / "__pycache__").glob("*.tmp"))
    assert (pkg / "a.py").read_text() == "x = 1\n"     # the sources untouched


def test_a_cache_that_cannot_be_written_is_left_alone(tmp_path):
    pkg = tmp_path / "fast"
    pkg.mkdir()
    (pkg / "a.py").write_text("x = 1\n")
    (pkg / "__pycache__").write_text("not a folder")    # no stamp can be written there
    assert not drop_stale_kernels(pkg)
    assert (pkg / "__pycache__").read_text() == "not a folder"
