"""A run directory and its manifest: step records, file checksums, resume decisions.

``manifest.json`` lists each file, the step that made it and its SHA-256, and
records for each step its settings and the checksums of its inputs. On a rerun
without ``force`` a step whose record matches (same settings, same input
checksums, outputs present with the recorded checksums) is skipped
("resuming: ..."); any other step is redone, and so is everything after it.

A :class:`RunDir` holds an OS lock (``fcntl.flock`` on :data:`LOCK_NAME`) from
its opening to :meth:`RunDir.close`: a second run (or report) on the same
directory refuses at once, naming the holder's PID.
"""

from __future__ import annotations

import contextlib
import datetime
import fcntl
import os
import shutil
import sys
from pathlib import Path

from beaminfer.errors import BeamInferError, OutputExistsError
from beaminfer.formats.files import (
    process_alive,
    remove_stale_temporaries,
    sha256_file,
    write_json_atomic,
)
from beaminfer.formats.products import MANIFEST, ProductError, read_json

#: The lock file of a run directory (it holds the PID of the run that holds the lock).
LOCK_NAME = ".beaminfer.lock"
#: The record of what each command wrote into a folder: its scenario and seeds
#: (:func:`claim_folder`).
OWNER_NAME = ".beaminfer-owner.json"
#: The folder's own bookkeeping files: a folder holding only these is empty.
HOUSEKEEPING = frozenset({LOCK_NAME, OWNER_NAME})
#: The least free space (bytes) a command starts with in its output folder.
MIN_FREE_BYTES = 64 * 2**20


class RunDirBusyError(BeamInferError):
    """Another process holds the run directory's lock."""


class DirLock:
    """The OS lock of a run directory, shared by the RunDirs of one process.

    ``fcntl.flock`` on :data:`LOCK_NAME`, whose text is the holder's PID. Other
    processes are refused; within one process the lock is counted, so a library
    caller may open the same directory again before closing it.

    Parameters
    ----------
    path : Path
        The run directory (made if absent).

    Raises
    ------
    RunDirBusyError
        Another process holds it.
    """

    _held: dict = {}  # resolved path -> [open lock file, count], this process's locks

    def __init__(self, path: Path):
        self.open = False
        made = not path.exists()
        path.mkdir(parents=True, exist_ok=True)
        self.key = path.resolve()
        entry = DirLock._held.get(self.key)
        if entry is None:
            entry = DirLock._held[self.key] = [self._acquire(path), 0, made]
        entry[1] += 1
        self.open = True

    @staticmethod
    def _acquire(path: Path):
        lock = path / LOCK_NAME
        while True:
            fh = open(lock, "a+")  # noqa: SIM115 - held open for the whole run
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                fh.seek(0)
                holder = fh.read().strip() or "unknown"
                fh.close()
                raise RunDirBusyError(
                    f"{path} is in use by another beaminfer process (PID {holder}); wait for "
                    "it to finish or choose another --out"
                ) from None
            try:  # the holder before us removes the file as it lets go: lock the live one
                same = os.stat(lock).st_ino == os.fstat(fh.fileno()).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            fh.close()
        fh.seek(0)
        _say_if_stale(path, fh.read().strip())
        fh.seek(0)
        fh.truncate()
        fh.write(f"{os.getpid()}\n")
        fh.flush()
        return fh

    def release(self) -> None:
        """Release this hold; the process's last hold removes the lock file and unlocks."""
        if not self.open:
            return
        self.open = False
        entry = DirLock._held[self.key]
        entry[1] -= 1
        if entry[1] == 0:
            del DirLock._held[self.key]
            with contextlib.suppress(OSError):
                (self.key / LOCK_NAME).unlink()
            entry[0].close()
            _remove_if_made_and_empty(self.key, entry[2])

    def __del__(self):
        self.release()

    @staticmethod
    def release_all() -> None:
        """Let go of every lock this process holds (a signal ends it: no unwinding)."""
        for key, entry in list(DirLock._held.items()):
            del DirLock._held[key]
            with contextlib.suppress(OSError):
                (key / LOCK_NAME).unlink()
            with contextlib.suppress(OSError):
                entry[0].close()
            _remove_if_made_and_empty(key, entry[2])


def _say_if_stale(path: Path, holder: str) -> None:
    """Say so when the lock file names a process that is gone: a killed command's lock
    (``fcntl.flock`` died with it, the file stayed), which this process now takes over."""
    if holder.isdigit() and int(holder) != os.getpid() and not process_alive(int(holder)):
        print(
            f"beaminfer: {path}: taking over the lock left by PID {holder}, a process that "
            "is gone (killed)",
            file=sys.stderr,
        )


def _remove_if_made_and_empty(folder: Path, made: bool) -> None:
    """Remove ``folder`` if this process made it and nothing was written into it (a
    refused or interrupted command leaves no empty folder behind)."""
    if not made:
        return
    with contextlib.suppress(OSError):
        entries = list(folder.iterdir())
        if all(q.name in HOUSEKEEPING for q in entries):  # the folder's own records only
            for q in entries:
                with contextlib.suppress(OSError):
                    q.unlink()
        folder.rmdir()  # only an empty folder goes


def now() -> str:
    """The current UTC time, ISO 8601 to the second."""
    return datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")


class RunDir:
    """A run directory and its manifest.

    Parameters
    ----------
    path : path-like
        The directory (created if absent).
    force : bool
        Redo every step, and write into a non-empty folder that is not a run directory.
    interrupt : Interrupt or None
        Checked before a step is recorded as done.

    Raises
    ------
    OutputExistsError
        ``path`` holds files but no manifest, and ``force`` is not set.
    BeamInferError
        The manifest is not valid JSON.
    """

    def __init__(self, path, *, force: bool, interrupt=None):
        self.path = Path(path)
        self.force = force
        self.manifest_path = self.path / MANIFEST
        self.manifest = {"steps": {}}
        existed = self.path.exists()
        self._lock = DirLock(self.path)
        try:
            self._open(existed)
        except BaseException:
            self.close()
            raise
        self.redo = force
        self.interrupt = interrupt

    def _open(self, existed: bool) -> None:
        if self.manifest_path.exists():
            try:
                self.manifest = read_json(self.manifest_path)
            except ProductError as exc:
                raise BeamInferError(
                    f"{self.manifest_path}: not a valid manifest ({exc.__cause__}); use --force"
                ) from exc
            if not isinstance(self.manifest, dict) or not isinstance(
                self.manifest.get("steps", {}), dict
            ):
                if not self.force:
                    raise BeamInferError(
                        f"{self.manifest_path}: not a valid manifest (expected a JSON object "
                        "with a 'steps' table); use --force"
                    )
                self.manifest = {"steps": {}}
            elif self.force:
                self.manifest.setdefault("steps", {})
        elif (
            existed
            and any(p.name not in HOUSEKEEPING for p in self.path.iterdir())
            and not self.force
        ):
            raise OutputExistsError(
                f"{self.path} is not empty and holds no {MANIFEST}: not a beaminfer run "
                "directory (use --force to write into it anyway)"
            )
        # the lock is held: a temporary file here is a killed run's, whatever its name
        for part in remove_stale_temporaries(self.path, unnamed=True):
            print(f"removing a temporary file left by a killed run: {part.name}")
        if not self.manifest_path.exists():
            # from its first moment the folder is a run directory: a run interrupted in
            # its first step leaves a folder the rerun resumes
            self.write_manifest(created=now())

    def close(self) -> None:
        """Release the directory's lock (idempotent)."""
        if self._lock is not None:
            self._lock.release()
            self._lock = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def rel(self, p) -> str:
        """``p`` relative to the run directory (as the manifest names files)."""
        return str(Path(p).resolve().relative_to(self.path.resolve()))

    def up_to_date(self, step: str, params: dict, inputs: list, expected=()) -> bool:
        """Whether ``step`` may be skipped; once a step is redone, all later ones are too.

        Parameters
        ----------
        step : str
            The step's name in the manifest.
        params : dict
            Its settings; a change redoes it.
        inputs : list of path-like
            Its input files; a changed checksum redoes it.
        expected : iterable of path-like
            Outputs the step must have recorded (a run made by an older version may lack
            one); a missing one redoes it.

        Returns
        -------
        bool
            True when the step's record matches and its outputs are intact.
        """
        if self.redo:
            return False
        rec = self.manifest.get("steps", {}).get(step)
        why = None
        if rec is None:
            why = "not done yet" if self.manifest_path.exists() else None
        elif rec.get("params") != params:
            why = "its settings changed"
        elif rec.get("inputs") != {self.rel(p): sha256_file(p) for p in inputs}:
            why = "its inputs changed"
        else:
            recorded = rec.get("outputs", {})
            for name in (self.rel(p) for p in expected):
                if name not in recorded:
                    why = f"{name} is missing or changed"
                    break
            for name, sha in recorded.items():
                f = self.path / name
                if why is None and (not f.exists() or sha256_file(f) != sha):
                    why = f"{name} is missing or changed"
                    break
        if rec is not None and why is None:
            print(f"resuming: {step} is up to date ({', '.join(rec['outputs'])}), skipped")
            return True
        if why:
            print(f"restarting from {step}: {why}")
        self.redo = True
        return False

    def record(self, step: str, params: dict, inputs: list, outputs: list, wall_s: float):
        """Record ``step`` as done (unless an interrupt arrived) and rewrite the manifest.

        Parameters
        ----------
        step : str
            The step's name.
        params : dict
            Its settings.
        inputs, outputs : list of path-like
            The files it read and wrote, checksummed now.
        wall_s : float
            Its wall time.
        """
        if self.interrupt is not None:
            self.interrupt.check()
        self.manifest.setdefault("steps", {})[step] = {
            "params": params,
            "inputs": {self.rel(p): sha256_file(p) for p in inputs},
            "outputs": {self.rel(p): sha256_file(p) for p in outputs},
            "finished": now(),
            "wall_s": wall_s,
        }
        self.write_manifest()

    def outputs(self, step: str) -> list[Path]:
        """The output files ``step`` recorded (none when it has not run)."""
        rec = self.manifest.get("steps", {}).get(step, {})
        return [self.path / k for k in rec.get("outputs", {})]

    def write_manifest(self, **extra) -> Path:
        """Update the manifest with ``extra``, list every recorded file, write it atomically.

        Parameters
        ----------
        **extra
            Top-level entries to set.

        Returns
        -------
        Path
            The manifest.
        """
        self.manifest.update(extra)
        files = []
        for step, rec in self.manifest.get("steps", {}).items():
            for name, sha in rec.get("outputs", {}).items():
                f = self.path / name
                files.append(
                    {
                        "path": name,
                        "step": step,
                        "sha256": sha,
                        "bytes": f.stat().st_size if f.exists() else None,
                    }
                )
        self.manifest["files"] = files
        return write_json_atomic(self.manifest_path, self.manifest, force=True)


def check_output_folder(path, flag: str = "--out") -> None:
    """Refuse an output folder that cannot be written, before any work.

    Parameters
    ----------
    path : path-like
        The folder (it may not exist yet).
    flag : str
        The option that named it, for the message.

    Raises
    ------
    BeamInferError
        ``path`` is a file; the nearest existing folder above it is not writable or has
        less than :data:`MIN_FREE_BYTES` free.
    """
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise BeamInferError(f"{flag} {p} is a file, not a folder")
    base = p
    while not base.exists():
        if base.parent == base:
            break
        base = base.parent
    if not base.is_dir():
        raise BeamInferError(f"{flag} {p}: {base} is a file, not a folder")
    if not os.access(base, os.W_OK | os.X_OK):
        raise BeamInferError(f"{flag} {p}: {base} is not writable")
    try:
        free = shutil.disk_usage(base).free
    except OSError:  # pragma: no cover - a file system that cannot say
        return
    if free < MIN_FREE_BYTES:
        raise BeamInferError(
            f"{flag} {p}: only {free / 2**20:.1f} MiB free on its disk (at least "
            f"{MIN_FREE_BYTES / 2**20:.0f} MiB needed)"
        )


def _owner_records(path: Path) -> dict:
    f = path / OWNER_NAME
    if not f.exists():
        return {}
    try:
        rec = read_json(f)
    except ProductError:
        return {}  # a damaged record is no claim; it is rewritten
    return rec if isinstance(rec, dict) else {}


def product_record(folder, command: str, key: str) -> dict | None:
    """What ``command`` recorded of its products ``key`` in ``folder`` (None: nothing).

    The record lives in the folder's :data:`OWNER_NAME`, under ``command`` then ``key``
    (``"sample"``, ``"elliptical"``): see :func:`write_product_record`.
    """
    entry = _owner_records(Path(folder)).get(command)
    rec = entry.get(key) if isinstance(entry, dict) else None
    return rec if isinstance(rec, dict) else None


def write_product_record(folder, command: str, key: str, record: dict) -> None:
    """Record ``record`` as ``command``'s products ``key`` in ``folder``'s :data:`OWNER_NAME`.

    A command that writes a group of products records ``{"identity": ..., "writer": PID,
    "outputs": None}`` before it renames them into place and ``{"identity": ...,
    "outputs": {name: SHA-256}}`` after: a rerun with the same identity finds them up to
    date (:func:`products_state`), and the leftovers of a killed writer are redone.
    """
    records = _owner_records(Path(folder))
    entry = records.get(command)
    entry = dict(entry) if isinstance(entry, dict) else {}
    entry[key] = record
    write_json_atomic(Path(folder) / OWNER_NAME, {**records, command: entry}, force=True)


def products_state(folder, command: str, key: str, identity: dict, paths) -> str:
    """What a rerun of ``command`` finds of its products ``paths`` in ``folder``.

    Returns
    -------
    str
        ``"up to date"``: every file is there with the checksum recorded for this
        ``identity``; ``"killed"``: a writer recorded them as being written and is gone (its
        leftovers are to be redone); ``"absent"``: none exists; ``"other"``: files of another
        run or of an older version (refused unless ``--force``).
    """
    paths = [Path(p) for p in paths]
    rec = product_record(folder, command, key)
    outputs = rec.get("outputs") if rec else None
    if rec and rec.get("identity") == identity and isinstance(outputs, dict):
        if set(outputs) == {p.name for p in paths} and all(
            p.is_file() and sha256_file(p) == outputs[p.name] for p in paths
        ):
            return "up to date"
    writer = rec.get("writer") if rec else None
    if rec and outputs is None and isinstance(writer, int):
        # gone, or this process (a library caller whose earlier write was interrupted)
        if writer == os.getpid() or not process_alive(writer):
            return "killed"
    return "other" if any(p.exists() for p in paths) else "absent"


class FolderClaim:
    """A command's hold on its output folder: the lock ``run`` takes and its owner record.

    Made by :func:`claim_folder`; :meth:`release` lets go (and removes the folder when the
    command made it and left nothing in it).
    """

    def __init__(self, path: Path, lock: DirLock, made: bool, record: dict | None = None):
        self.path, self.lock, self.made, self.record = path, lock, made, record

    def release(self, succeeded: bool = False) -> None:
        """Let go of the lock (after writing the owner record if the command
        ``succeeded``); remove the folder if this command made it and it is empty."""
        if succeeded and self.record is not None and self.path.is_dir():
            with contextlib.suppress(OSError):
                write_json_atomic(self.path / OWNER_NAME, self.record, force=True)
        self.lock.release()
        if self.made and self.path.is_dir():
            left = [q for q in self.path.iterdir() if q.name not in HOUSEKEEPING]
            if not left:
                for q in self.path.iterdir():
                    with contextlib.suppress(OSError):
                        q.unlink()
                with contextlib.suppress(OSError):
                    self.path.rmdir()


def claim_folder(path, command: str, identity: dict | None, *, force: bool) -> FolderClaim:
    """Take a command's output folder: checked, locked, and refused if it holds another run.

    Every command that writes a folder calls this (through
    :func:`beaminfer.workflow.command.execute`), so ``simulate``, ``run``, ``validate``,
    ``campaign``, ``window`` ... share one lock (:class:`DirLock`, the one ``run``
    takes) and one rule: a folder whose :data:`OWNER_NAME` says this command wrote it
    with another scenario or other seeds (``identity``) is refused unless ``force``.

    Parameters
    ----------
    path : path-like
        The output folder.
    command : str
        The command's name (``"simulate"``).
    identity : dict or None
        What makes this command's output this run's (scenario checksum, seeds); None: the
        command has none (it is only locked).
    force : bool
        Take the folder over from another run.

    Returns
    -------
    FolderClaim

    Raises
    ------
    BeamInferError
        The folder cannot be written (:func:`check_output_folder`), another process holds
        it (:class:`RunDirBusyError`), or it holds another run.
    """
    p = Path(path)
    check_output_folder(p)
    made = not p.exists()
    lock = DirLock(p)
    claim = FolderClaim(p, lock, made)
    try:
        if identity is not None:
            records = _owner_records(p)
            previous = records.get(command)
            if previous is not None and previous != identity and not force:
                diff = sorted(
                    k for k in set(previous) | set(identity) if previous.get(k) != identity.get(k)
                )
                raise OutputExistsError(
                    f"{p} holds the output of another {command} run (different "
                    f"{', '.join(diff)}): choose another --out, or --force to replace it"
                )
            if previous != identity:  # written when the command succeeds (release)
                claim.record = {**records, command: identity}
    except BaseException:
        claim.release()
        raise
    return claim
