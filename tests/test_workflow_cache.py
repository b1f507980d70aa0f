"""JAX's persistent compile cache: unusable folders switch it off, bad entries are removed;
each with one line, not a warning per entry."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from beaminfer.runtime import compile_cache_folder

ROOT = Path(__file__).resolve().parents[1]
PROGRAM = """
import sys
from pathlib import Path
from beaminfer.runtime import enable_compile_cache, enable_float64
enable_float64()
print("cache:", enable_compile_cache(Path(sys.argv[1])))
import jax, jax.numpy as jnp
for n in range(1, 6):
    jax.jit(lambda x: jnp.sin(x) * n + jnp.cos(x) ** n)(jnp.arange(float(n))).block_until_ready()
"""


def _run(root: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT / "src") + os.pathsep + env.get("PYTHONPATH", "")
    return subprocess.run(
        [sys.executable, "-c", PROGRAM, str(root)],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )


def _lines(stderr: str) -> list[str]:
    return [line for line in stderr.splitlines() if "cache" in line.lower()]


def test_unreadable_entries_are_found_and_removed_with_their_access_times(tmp_path):
    """The check itself, in this process (the end-to-end run below takes three fresh
    interpreters): entries that do not decompress go, with their ``-atime`` files; good
    ones stay; an entry older than the last check is not read again."""
    from jax._src.compilation_cache import compress_executable

    from beaminfer.runtime import CHECKED_STAMP, _remove_unreadable_entries

    folder = tmp_path / "jax"
    folder.mkdir()
    rng = np.random.default_rng(0)
    good = [compress_executable(rng.bytes(4000)) for _ in range(3)]
    for k, blob in enumerate(good):
        (folder / f"good{k}-cache").write_bytes(blob)
        (folder / f"good{k}-atime").write_bytes(b"1")
    for k, blob in enumerate(good[:2]):  # cut short, as by a kill mid-write
        (folder / f"cut{k}-cache").write_bytes(blob[: len(blob) // 2])
        (folder / f"cut{k}-atime").write_bytes(b"1")
    (folder / "tiny-cache").write_bytes(b"x")
    assert _remove_unreadable_entries(folder) == 3
    assert sorted(p.name for p in folder.iterdir()) == sorted(
        [CHECKED_STAMP] + [f"good{k}-{s}" for k in range(3) for s in ("atime", "cache")]
    )
    old = folder / "old-cache"  # damaged, but written before the last check: not read
    old.write_bytes(b"damaged")
    past = (folder / CHECKED_STAMP).stat().st_mtime - 60.0
    os.utime(old, (past, past))
    assert _remove_unreadable_entries(folder) == 0 and old.exists()


# slow (issue 27, ~9 s): three fresh interpreters each importing JAX and compiling; the
# check itself stays fast above
@pytest.mark.slow
def test_truncated_entries_are_removed_with_one_line(tmp_path):
    first = _run(tmp_path)
    assert first.returncode == 0, first.stderr[-2000:]
    entries = sorted(compile_cache_folder(tmp_path).glob("*-cache"))
    assert len(entries) >= 5
    for e in entries:  # cut short, as by a kill mid-write
        e.write_bytes(e.read_bytes()[: max(1, e.stat().st_size // 2)])
    second = _run(tmp_path)
    assert second.returncode == 0, second.stderr[-2000:]
    assert "Error reading persistent compilation cache" not in second.stderr
    assert _lines(second.stderr) == [
        f"beaminfer: removed {len(entries)} unreadable entries from the compile cache "
        f"{compile_cache_folder(tmp_path)}"
    ]
    third = _run(tmp_path)  # repaired: rewritten by the second run, read cleanly now
    assert _lines(third.stderr) == [], third.stderr[-2000:]


def test_a_cache_folder_that_cannot_be_made_switches_the_cache_off(tmp_path):
    (tmp_path / "jax").write_text("a file where the folder should be")
    res = _run(tmp_path)
    assert res.returncode == 0, res.stderr[-2000:]
    assert "cache: None" in res.stdout
    assert _lines(res.stderr) == [
        f"beaminfer: the compile cache {compile_cache_folder(tmp_path)} cannot be written; "
        "compiling without it (slower)"
    ]


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into a read-only folder")
def test_a_read_only_cache_folder_switches_the_cache_off(tmp_path):
    first = _run(tmp_path)
    assert first.returncode == 0, first.stderr[-2000:]
    folder = compile_cache_folder(tmp_path)
    folder.chmod(0o555)
    try:
        res = _run(tmp_path)
    finally:
        folder.chmod(0o755)
    assert res.returncode == 0 and "cache: None" in res.stdout, res.stderr[-2000:]
    assert "Error" not in res.stderr
    assert len(_lines(res.stderr)) == 1 and "cannot be written" in res.stderr


def test_each_kind_of_machine_has_its_own_cache_folder(tmp_path):
    """XLA's CPU code is for the host's instruction set, and JAX's cache key does not name
    it: the folder does (architecture, CPU model, feature flags; their order is no
    difference, a flag more is)."""
    from beaminfer.runtime import host_tag

    amd = "processor\t: 0\nmodel name\t: AMD EPYC\nflags\t\t: fpu sse2 avx2\n"
    same = "processor\t: 1\nmodel name\t: AMD EPYC\nflags\t\t: avx2 fpu sse2\n"
    avx512 = "processor\t: 0\nmodel name\t: AMD EPYC\nflags\t\t: fpu sse2 avx2 avx512f\n"
    intel = "processor\t: 0\nmodel name\t: Intel Xeon\nflags\t\t: fpu sse2 avx2\n"
    arm = "processor\t: 0\nFeatures\t: fp asimd sve\nCPU implementer\t: 0x41\nCPU part\t: 0xd40\n"
    tags = [host_tag(t) for t in (amd, same, avx512, intel, arm)]
    assert tags[0] == tags[1] and len(set(tags)) == 4
    assert all(t.split("-")[-1].isalnum() and len(t.split("-")[-1]) == 12 for t in tags)
    folder = compile_cache_folder(tmp_path)
    assert folder.parent == tmp_path / "jax" and folder.name == host_tag()
