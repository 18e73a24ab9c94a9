"""Atomic outputs (hrcmap._io): never written through a symbolic link, nothing half-written."""

import os
import stat

import pytest

from hrcmap._io import atomic_path, write_bytes_atomic, write_text_atomic


def _plant(tmp_path, name):
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    (tmp_path / "out").mkdir()
    target = tmp_path / "out" / name
    target.symlink_to(victim)
    return victim, target


@pytest.mark.parametrize("writer", ["bytes", "text", "path"])
def test_symlink_at_target_is_replaced_not_followed(tmp_path, writer):
    victim, target = _plant(tmp_path, "report.html")
    if writer == "bytes":
        write_bytes_atomic(target, b"<html>new</html>")
    elif writer == "text":
        write_text_atomic(target, "<html>new</html>")
    else:
        with atomic_path(target) as tmp:
            assert tmp.parent == target.parent and tmp.suffix == ".html"
            tmp.write_text("<html>new</html>")
    assert victim.read_text() == "precious"
    assert not target.is_symlink() and target.is_file()
    assert target.read_text() == "<html>new</html>"
    assert sorted(p.name for p in target.parent.iterdir()) == ["report.html"]


def test_dangling_symlink_is_replaced(tmp_path):
    target = tmp_path / "frame.png"
    target.symlink_to(tmp_path / "nowhere" / "x.png")
    write_bytes_atomic(target, b"png")
    assert not target.is_symlink() and target.read_bytes() == b"png"
    assert not (tmp_path / "nowhere").exists()


def test_error_keeps_old_file_and_removes_temporary(tmp_path):
    target = tmp_path / "validation.json"
    target.write_text("old")
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("boom")
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["validation.json"]


def test_mode_follows_umask(tmp_path):
    old = os.umask(0o027)
    os.umask(old)
    target = write_text_atomic(tmp_path / "a.json", "{}")
    assert stat.S_IMODE(target.stat().st_mode) == 0o666 & ~old


def test_check_output_dir(tmp_path):
    from hrcmap._errors import InputError
    from hrcmap._io import check_output_dir

    (tmp_path / "file").write_text("x")
    (tmp_path / "dangling").symlink_to(tmp_path / "gone")
    (tmp_path / "linkdir").symlink_to(tmp_path)
    for bad, why in ((tmp_path / "file", "not a folder"),
                     (tmp_path / "file" / "sub" / "out", "beneath"),
                     (tmp_path / "dangling", "dangling"),
                     (tmp_path / "dangling" / "out", "dangling")):
        with pytest.raises(InputError, match=why) as exc:
            check_output_dir(bad)
        assert exc.value.field == "--out"
    for good in (tmp_path, tmp_path / "new" / "deeper", tmp_path / "linkdir" / "new"):
        assert check_output_dir(good) == good
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dangling", "file", "linkdir"]


def test_block_that_removes_the_temporary_leaves_target(tmp_path):
    target = tmp_path / "frame.png"
    target.write_bytes(b"old")
    with atomic_path(target) as tmp:
        tmp.unlink()
    assert target.read_bytes() == b"old" and [p.name for p in tmp_path.iterdir()] == [
        "frame.png"]
