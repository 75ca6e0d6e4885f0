"""Output files are written completely or not at all."""
import pytest

from missionkit.files import write_atomic


def test_existing_file_survives_a_failed_write(tmp_path, monkeypatch):
    target = tmp_path / "summary.json"
    target.write_text("old")

    def broken_replace(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr("missionkit.files.os.replace", broken_replace)
    with pytest.raises(OSError):
        write_atomic(target, "new contents")
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["summary.json"]


def test_write_replaces_whole_file(tmp_path):
    target = tmp_path / "a" / "b.txt"
    write_atomic(target, "x" * 10)
    write_atomic(target, "y")
    assert target.read_text() == "y"
