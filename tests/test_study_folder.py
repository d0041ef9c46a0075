"""The folder of ``cdpr-drake run`` (StudyFolder): a previous run moved aside or deleted whole,
another tool's files left alone, ``INCOMPLETE`` until ``COMPLETE``, one-line path errors."""

import os

import pytest

from cdpr_drake.sim import run_folder
from cdpr_drake.sim.run_folder import (
    COMPLETE_MARKER, INCOMPLETE_MARKER, OutputError, StudyFolder)
from cdpr_drake.studies.experiment import RUN_ENTRIES


def _previous_run(folder):
    (folder / "logs" / "stiffness").mkdir(parents=True)
    (folder / "logs" / "stiffness" / "COMPLETE").write_text("old\n")
    (folder / "summary.json").write_text('{"old": true}')
    (folder / "summary.md").write_text("old summary")
    (folder / COMPLETE_MARKER).write_text("old\n")
    (folder / "bench").mkdir()  # make bench's results: not the run's
    (folder / "bench" / "bench.json").write_text("{}")


def test_a_used_folder_is_moved_aside_whole_and_other_files_are_kept(tmp_path):
    folder = tmp_path / "results"
    folder.mkdir()
    _previous_run(folder)
    study = StudyFolder(folder, RUN_ENTRIES)
    assert study.previous is not None
    previous = os.path.basename(study.previous)
    assert previous.startswith("results.previous-") and os.path.dirname(study.previous) == str(
        tmp_path)
    assert sorted(os.listdir(folder)) == ["INCOMPLETE", "bench"]
    assert sorted(os.listdir(study.previous)) == ["COMPLETE", "logs", "summary.json",
                                                  "summary.md"]
    assert (tmp_path / previous / "summary.json").read_text() == '{"old": true}'
    study.complete()
    assert sorted(os.listdir(folder)) == ["COMPLETE", "bench"]


def test_overwrite_deletes_the_previous_run_and_nothing_else(tmp_path):
    folder = tmp_path / "results"
    folder.mkdir()
    _previous_run(folder)
    study = StudyFolder(folder, RUN_ENTRIES, overwrite=True)
    assert study.previous is None
    assert sorted(os.listdir(folder)) == ["INCOMPLETE", "bench"]
    assert sorted(os.listdir(tmp_path)) == ["results"]  # no trash left beside it


def test_a_folder_caught_half_cleared_has_lost_its_complete_marker_first(tmp_path,
                                                                         monkeypatch):
    folder = tmp_path / "results"
    folder.mkdir()
    _previous_run(folder)
    real_rename, calls = os.rename, []

    def interrupted(src, dst):
        if calls:
            raise KeyboardInterrupt  # Ctrl-C after the first rename
        calls.append(src)
        real_rename(src, dst)

    monkeypatch.setattr(run_folder.os, "rename", interrupted)
    with pytest.raises(KeyboardInterrupt):
        StudyFolder(folder, RUN_ENTRIES)
    assert [os.path.basename(c) for c in calls] == [COMPLETE_MARKER]
    assert not (folder / COMPLETE_MARKER).exists()  # the old summary is no longer "whole"


@pytest.mark.parametrize("make_path, expected", [
    (lambda t: (t / "file").write_text("x") and t / "file", "is a file, not a folder"),
    (lambda t: (t / "file").write_text("x") and t / "file" / "results",
     "Not a directory (ENOTDIR); a part of the path is a file"),
])
def test_path_errors_are_one_line_without_a_raw_errno(tmp_path, make_path, expected):
    with pytest.raises(OutputError) as info:
        StudyFolder(make_path(tmp_path), RUN_ENTRIES)
    assert expected in str(info.value) and "[Errno" not in str(info.value)


def test_a_full_disk_is_refused_before_anything_moves(tmp_path, monkeypatch):
    folder = tmp_path / "results"
    folder.mkdir()
    _previous_run(folder)
    usage = run_folder.shutil.disk_usage(tmp_path)
    monkeypatch.setattr(run_folder.shutil, "disk_usage", lambda p: usage._replace(free=10))
    with pytest.raises(OutputError, match=rf"cannot write the run into {folder}: it needs "
                                          r"about 1\.5 MB, and the disk .* has 10 bytes free"):
        StudyFolder(folder, RUN_ENTRIES, needed=1_500_000)
    assert (folder / COMPLETE_MARKER).exists() and not (folder / INCOMPLETE_MARKER).exists()
