import errno
import os

import pytest

from dcl_sym.errors import DiskFullError, OutputPathError
from dcl_sym.fileio import (
    atomic_write_bytes,
    atomic_write_files,
    atomic_write_text,
    check_not_an_input,
    check_output_dir,
    check_output_file,
)


def test_writes_and_creates_folders(tmp_path):
    path = atomic_write_text(tmp_path / "a" / "b.txt", "héllo")
    assert path.read_text(encoding="utf-8") == "héllo"
    assert os.listdir(tmp_path / "a") == ["b.txt"]


def test_failed_write_keeps_the_previous_file_and_leaves_no_temp(tmp_path, monkeypatch):
    target = tmp_path / "r.json"
    atomic_write_text(target, "old")

    def broken_replace(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", broken_replace)
    with pytest.raises(OSError, match="disk full"):
        atomic_write_bytes(target, b"new")
    assert target.read_text() == "old"
    assert os.listdir(tmp_path) == ["r.json"]


@pytest.mark.parametrize("name, message", [
    ("folder", "is a folder; give a file name, e.g. `.*folder/result.npz`"),
    ("run.csv", r"must end in .npz or .h5, got .csv"),
    ("file/run.npz", "is a file, not a folder"),
])
def test_output_file_checks(tmp_path, name, message):
    (tmp_path / "folder").mkdir()
    (tmp_path / "file").write_text("x")
    with pytest.raises(OutputPathError, match=message):
        check_output_file(tmp_path / name, (".npz", ".h5"))


def test_output_checks_pass_and_write_nothing(tmp_path):
    assert check_output_file(tmp_path / "a" / "b" / "run.NPZ", (".npz",)).name == "run.NPZ"
    assert check_output_dir(tmp_path / "new" / "figs") == tmp_path / "new" / "figs"
    (tmp_path / "old.npz").write_text("previous")
    check_output_file(tmp_path / "old.npz", (".npz",))  # replaced atomically later
    assert sorted(p.name for p in tmp_path.iterdir()) == ["old.npz"]


def test_output_dir_checks(tmp_path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(OutputPathError, match="is a file; give a folder"):
        check_output_dir(tmp_path / "file")
    with pytest.raises(OutputPathError, match="`.*file` is a file, not a folder"):
        check_output_dir(tmp_path / "file" / "sub")


def test_unwritable_folder_is_refused():
    # /proc refuses new files even to root, unlike a folder without write permission
    with pytest.raises(OutputPathError, match="cannot write in `/proc`"):
        check_output_dir("/proc/dcl_sym/out")


def test_a_full_disk_is_one_error_naming_the_folder_and_the_space(tmp_path, monkeypatch):
    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "fsync", full)
    with pytest.raises(DiskFullError, match=f"no space left in {tmp_path} for `r.json`: it "
                                            "needs about 3 B, .* are free") as exc:
        atomic_write_text(tmp_path / "r.json", "new")
    assert isinstance(exc.value, OSError) and exc.value.errno == errno.ENOSPC
    assert exc.value.exit_code == 1
    assert os.listdir(tmp_path) == []


def test_another_failed_write_names_the_file(tmp_path, monkeypatch):
    def broken(fd):
        raise OSError(errno.EIO, "Input/output error")

    monkeypatch.setattr(os, "fsync", broken)
    with pytest.raises(OSError, match="Input/output error") as exc:
        atomic_write_text(tmp_path / "r.json", "new")
    assert exc.value.filename == str(tmp_path / "r.json")
    assert os.listdir(tmp_path) == []


def test_a_short_write_is_refused(tmp_path, monkeypatch):
    real = os.fstat
    monkeypatch.setattr(os, "fstat", lambda fd: os.stat_result(
        (*real(fd)[:6], 1, *real(fd)[7:])))  # st_size: 1 byte of 3
    with pytest.raises(OSError, match="wrote 1 of 3 bytes"):
        atomic_write_text(tmp_path / "r.json", "new")
    assert os.listdir(tmp_path) == []


def _pair(tmp_path):
    return {tmp_path / "x.csv.metrics.json": b"{}", tmp_path / "x.csv": b"t [s]\n"}


def test_a_set_of_files_is_written_together(tmp_path):
    paths = atomic_write_files(_pair(tmp_path))
    assert [p.name for p in paths] == ["x.csv.metrics.json", "x.csv"]
    assert sorted(os.listdir(tmp_path)) == ["x.csv", "x.csv.metrics.json"]  # no temp left
    assert (tmp_path / "x.csv").read_bytes() == b"t [s]\n"


def test_a_set_its_check_refuses_leaves_the_previous_set(tmp_path):
    atomic_write_files({p: b"old" for p in _pair(tmp_path)})
    seen = []

    def refuse(folder):
        seen.extend(sorted(os.listdir(folder)))  # the files, under their own names
        raise OutputPathError("refused")

    with pytest.raises(OutputPathError, match="refused"):
        atomic_write_files(_pair(tmp_path), check=refuse)
    assert seen == ["x.csv", "x.csv.metrics.json"]
    assert sorted(os.listdir(tmp_path)) == ["x.csv", "x.csv.metrics.json"]
    assert {p.read_bytes() for p in tmp_path.iterdir()} == {b"old"}


def test_a_set_that_fails_while_moved_in_leaves_no_half(tmp_path, monkeypatch):
    atomic_write_files({p: b"old" for p in _pair(tmp_path)})
    real, calls = os.replace, []

    def second_fails(src, dst):
        calls.append(dst)
        if len(calls) == 2:
            raise OSError(errno.EIO, "Input/output error")
        real(src, dst)

    monkeypatch.setattr(os, "replace", second_fails)
    with pytest.raises(OSError, match="Input/output error"):
        atomic_write_files(_pair(tmp_path))
    # the record was removed first, its new side file removed again: no mismatched pair
    assert os.listdir(tmp_path) == []


def test_files_written_together_share_a_folder(tmp_path):
    with pytest.raises(OutputPathError, match="must share a folder"):
        atomic_write_files({tmp_path / "a": b"", tmp_path / "sub" / "b": b""})


def test_a_link_is_written_through_to_its_target(tmp_path):
    target = tmp_path / "data" / "r.json"
    target.parent.mkdir()
    target.write_text("old")
    link = tmp_path / "r.json"
    link.symlink_to(target)
    assert check_output_file(link, (".json",)) == target
    assert atomic_write_text(link, "new") == link
    assert link.is_symlink() and target.read_text() == "new"
    assert os.listdir(target.parent) == ["r.json"]  # no temporary left beside it
    dangling = tmp_path / "d.json"
    dangling.symlink_to(tmp_path / "data" / "made.json")
    atomic_write_text(dangling, "made")
    assert dangling.is_symlink() and (tmp_path / "data" / "made.json").read_text() == "made"


def test_a_link_to_a_folder_is_checked_at_its_target(tmp_path):
    (tmp_path / "folder").mkdir()
    (tmp_path / "link.npz").symlink_to(tmp_path / "folder")
    with pytest.raises(OutputPathError, match="is a folder"):
        check_output_file(tmp_path / "link.npz", (".npz",))
    (tmp_path / "gone").symlink_to(tmp_path / "nowhere")
    with pytest.raises(OutputPathError, match="is a link to .*nowhere`, which does not exist"):
        check_output_dir(tmp_path / "gone")


def test_an_output_that_is_an_input_is_refused(tmp_path):
    scenario = tmp_path / "s.toml"
    scenario.write_text("")
    (tmp_path / "alias.toml").symlink_to(scenario)
    check_not_an_input(tmp_path / "other.toml", [scenario, None])
    for out in (scenario, tmp_path / "alias.toml", tmp_path / "." / "s.toml"):
        with pytest.raises(OutputPathError, match="is the input .*: writing it would replace"):
            check_not_an_input(out, [None, scenario])
