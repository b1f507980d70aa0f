"""What a rerun finds after a kill (issue 28): a stale lock taken over with a message,
product records that make a rerun resume, and a killed writer's leftovers redone."""

from __future__ import annotations

import os
import subprocess
import sys

from beaminfer.workflow.rundir import (
    LOCK_NAME,
    OWNER_NAME,
    DirLock,
    RunDir,
    claim_folder,
    products_state,
    write_product_record,
)


def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def test_a_stale_lock_of_a_dead_process_is_taken_over_with_a_message(tmp_path, capsys):
    """SIGKILL leaves the lock file (flock died with its holder): the next command takes
    it, says whose it was, and writes its own PID; a lock file naming this process or
    holding no PID is taken silently."""
    out = tmp_path / "run"
    out.mkdir()
    dead = _dead_pid()
    (out / LOCK_NAME).write_text(f"{dead}\n")
    rd = RunDir(out, force=False)
    try:
        err = capsys.readouterr().err
        assert f"taking over the lock left by PID {dead}, a process that is gone" in err
        assert (out / LOCK_NAME).read_text().strip() == str(os.getpid())
    finally:
        rd.close()
    assert not (out / LOCK_NAME).exists()
    (out / LOCK_NAME).write_text("")
    DirLock(out).release()
    assert "taking over" not in capsys.readouterr().err


def test_a_claim_of_a_folder_holding_only_records_leaves_no_folder(tmp_path):
    """A command that made its folder and left only its records there (interrupted
    before its products) removes the folder again."""
    out = tmp_path / "new"
    claim = claim_folder(out, "sample", None, force=False)
    write_product_record(out, "sample", "elliptical", {"identity": {}, "writer": 1})
    DirLock.release_all()  # what a signal's hard exit does
    claim.lock.open = False
    assert not out.exists()


def _files(folder, text="x"):
    paths = [folder / "a.nc", folder / "b.json"]
    for p in paths:
        p.write_text(text)
    return paths


def test_products_state_up_to_date_other_killed_absent(tmp_path):
    ident = {"seed": 1, "tods": [{"sha256": "ab"}]}
    paths = [tmp_path / "a.nc", tmp_path / "b.json"]
    assert products_state(tmp_path, "sample", "e", ident, paths) == "absent"
    _files(tmp_path)
    assert products_state(tmp_path, "sample", "e", ident, paths) == "other"  # no record
    from beaminfer.formats.files import sha256_file

    outputs = {p.name: sha256_file(p) for p in paths}
    write_product_record(tmp_path, "sample", "e", {"identity": ident, "outputs": outputs})
    assert products_state(tmp_path, "sample", "e", ident, paths) == "up to date"
    assert products_state(tmp_path, "sample", "e", {**ident, "seed": 2}, paths) == "other"
    assert products_state(tmp_path, "sample", "other", ident, paths) == "other"
    paths[0].write_text("edited")
    assert products_state(tmp_path, "sample", "e", ident, paths) == "other"
    # a writer recorded as writing, now gone: its leftovers are to be redone
    write_product_record(
        tmp_path, "sample", "e", {"identity": ident, "writer": _dead_pid(), "outputs": None}
    )
    assert products_state(tmp_path, "sample", "e", ident, paths) == "killed"
    live = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        write_product_record(
            tmp_path, "sample", "e", {"identity": ident, "writer": live.pid, "outputs": None}
        )
        assert products_state(tmp_path, "sample", "e", ident, paths) == "other"  # still writing
    finally:
        live.kill()
        live.wait()
    assert (tmp_path / OWNER_NAME).is_file()
