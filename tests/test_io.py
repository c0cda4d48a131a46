import pytest

from crunner_gym.io import atomic_write, write_text_atomic


def test_failed_write_keeps_the_old_file(tmp_path):
    path = write_text_atomic("old", tmp_path / "f.txt")

    def broken(f):
        f.write("partial")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError, match="disk full"):
        atomic_write(path, broken)
    assert path.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["f.txt"]   # no temp file left behind
