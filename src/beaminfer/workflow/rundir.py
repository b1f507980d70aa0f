"""A run directory and its manifest: step records, file checksums, resume decisions.

``manifest.json`` lists each file, the step that made it and its SHA-256, and
records for each step its settings and the checksums of its inputs. On a rerun
without ``force`` a step whose record matches (same settings, same input
checksums, outputs present with the recorded checksums) is skipped
("resuming: ..."); any other step is redone, and so is everything after it.
"""

from __future__ import annotations

import datetime
from pathlib import Path

from beaminfer.errors import BeamInferError, OutputExistsError
from beaminfer.formats.files import sha256_file, write_json_atomic
from beaminfer.formats.products import MANIFEST, ProductError, read_json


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
        if self.manifest_path.exists():
            try:
                self.manifest = read_json(self.manifest_path)
            except ProductError as exc:
                raise BeamInferError(
                    f"{self.manifest_path}: not a valid manifest ({exc.__cause__}); use --force"
                ) from exc
        elif self.path.exists() and any(self.path.iterdir()) and not force:
            raise OutputExistsError(
                f"{self.path} is not empty and holds no {MANIFEST}: not a beaminfer run "
                "directory (use --force to write into it anyway)"
            )
        self.path.mkdir(parents=True, exist_ok=True)
        for part in sorted(self.path.glob(".*.part")):
            print(f"removing a temporary file left by a killed run: {part.name}")
            part.unlink()
        self.redo = force
        self.interrupt = interrupt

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
