"""One command at a time in a design folder (actuator_fe.folder_lock)."""

from __future__ import annotations

import re
import signal
import subprocess
import sys
import textwrap

import pytest

from actuator_fe.cli_base import UsageError
from design.folder_lock import LOCK_NAME, folder_lock
from actuator_fe.library import write_synthetic_library
from design.__main__ import main as design_main

pytest.importorskip("fcntl")

SMALL = ('thickness_mm = [4.0, 3.0]\nK_max = [0.6, 1.1]\nT_max = [0.12, 0.3]\n'
         'population = 6\nmax_generations = 2\nrestarts = 0\nmode = "physical"\n')


def test_a_second_holder_is_refused_and_the_lock_file_goes(tmp_path):
    with folder_lock(tmp_path, "--out") as folder:
        assert folder == tmp_path and (tmp_path / LOCK_NAME).is_file()
        with pytest.raises(UsageError, match=r"--out .* is in use by process \d+; wait"):
            with folder_lock(tmp_path, "--out"):
                pass
    assert not (tmp_path / LOCK_NAME).exists()
    with folder_lock(tmp_path):  # free again
        pass


def _hold_in_child(folder):
    """A child process that holds ``folder``'s lock until it is killed."""
    code = textwrap.dedent(f"""
        import sys, time
        from design.folder_lock import folder_lock
        with folder_lock({str(folder)!r}):
            print("held", flush=True)
            time.sleep(60)
    """)
    child = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    assert child.stdout.readline().strip() == "held"
    return child


def test_a_design_run_into_a_busy_folder_stops_with_one_line(tmp_path, capsys):
    library = write_synthetic_library(tmp_path / "synthetic.h5")
    target = tmp_path / "small.toml"
    target.write_text(SMALL)
    out = tmp_path / "o"
    out.mkdir()
    (out / "design.json").write_text('{"optimiser": {}, "files": {}}')  # an earlier run's
    child = _hold_in_child(out)
    try:
        assert design_main(["run", str(target), "--library", str(library), "--out", str(out), "--quiet"]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and re.search(rf"in use by process {child.pid}", err), err
        assert (out / "design.json").is_file()  # nothing of the holder's was removed
        assert design_main(["sensitivity", str(out)]) == 2
        assert "in use by process" in capsys.readouterr().err
    finally:
        child.send_signal(signal.SIGKILL)  # a killed holder: the kernel drops its lock
        child.wait()
    assert (out / LOCK_NAME).exists()  # left by the killed process, but not held
    assert design_main(["run", str(target), "--library", str(library), "--out", str(out), "--quiet"]) in (0, 1)
    assert not (out / LOCK_NAME).exists()


def test_a_link_or_a_folder_in_the_lock_files_place_is_refused_and_left_alone(tmp_path):
    precious = tmp_path / "precious.txt"
    precious.write_text("keep me")
    link = tmp_path / "a"
    link.mkdir()
    (link / LOCK_NAME).symlink_to(precious)
    with pytest.raises(UsageError, match="cannot create its lock file"):
        with folder_lock(link):
            pass
    assert precious.read_text() == "keep me" and (link / LOCK_NAME).is_symlink()
    (tmp_path / "b" / LOCK_NAME).mkdir(parents=True)
    with pytest.raises(UsageError, match=r"lock file \.design-run\.lock \(Is a directory\)"):
        with folder_lock(tmp_path / "b"):
            pass
    assert (tmp_path / "b" / LOCK_NAME).is_dir()
