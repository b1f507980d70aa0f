"""A full-rate TOD's off-beam samples as Welch periodograms (``beaminfer noise``, any TOD).

A sample is used when it is unflagged and its planet direction lies further than
``radius`` from the nominal beam centre (``x_star_nominal``, ``y_star_nominal``): the
planet contributes nothing there. The used samples, in time order, are cut into runs of
consecutive samples (a time step more than 1 % off 1/f_s, a flagged or in-beam sample
ends a run: gaps are never interpolated over). Each run is cut into as many
non-overlapping chunks of ``L`` samples as it holds (``L`` the median run length, at most
:data:`MAX_CHUNK`; shorter runs are left out). Each chunk's mean is removed, it is
tapered by a Hann window w and its one-sided periodogram

    I_k = 2 |sum_n w_n x_n e^{-2 pi i k n / L}|^2 / (f_s sum_n w_n^2),   f_k = k f_s / L,

has the expectation P(f_k) (for a PSD that varies slowly over the window's width), with
P the one-sided PSD (white: 2 sigma^2 / f_s). The periodograms of all chunks are
averaged (Welch). Bins k < :data:`FIRST_BIN` (the removed mean and its leakage) are left
out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from beaminfer.errors import BeamInferError

#: the longest chunk (samples): longer runs are cut into several
MAX_CHUNK = 65536
#: the shortest chunk that resolves anything below the white level
MIN_CHUNK = 16
#: the first periodogram bin used (bin 0 is the removed mean, bin 1 its taper leakage)
FIRST_BIN = 2


@dataclass(frozen=True)
class WelchSpectrum:
    """The averaged periodogram of a TOD's off-beam chunks and how it was made."""

    freq_hz: np.ndarray  # (K,) the bins used
    power_mk2_s: np.ndarray  # (K,) the mean periodogram over the chunks
    n_chunks: int
    chunk_samples: int
    sample_rate_hz: float
    f_min_hz: float  # 1 / the TOD's span: the lowest frequency of the likelihood's grid
    radius_rad: float
    n_samples: int  # samples in the chunks
    n_masked: int  # samples left out as in-beam or flagged
    taper_dof_factor: float  # L sum w^4 / (sum w^2)^2: the variance inflation of the taper

    def selection(self) -> dict:
        """The selection settings, JSON-able (``noise_<stem>.json``'s ``selection``)."""
        return {
            "method": "welch",
            "radius_rad": self.radius_rad,
            "chunks": self.n_chunks,
            "chunk_samples": self.chunk_samples,
            "samples_used": self.n_samples,
            "samples_masked": self.n_masked,
            "sample_rate_hz": self.sample_rate_hz,
            "f_min_hz": self.f_min_hz,
            "f_lowest_bin_hz": float(self.freq_hz[0]),
            "n_circles_averaged": 1,
        }


def runs(time_s: np.ndarray, good: np.ndarray, dt_s: float) -> list[np.ndarray]:
    """Index arrays (into the time-sorted samples) of the runs of consecutive good samples.

    Parameters
    ----------
    time_s : ndarray
        Sample times (s), sorted.
    good : ndarray of bool
        The samples that may be used.
    dt_s : float
        The sampling interval 1/f_s (s).

    Returns
    -------
    list of ndarray
        One index array per run, in time order.
    """
    step_ok = np.abs(np.diff(time_s) - dt_s) <= 0.01 * dt_s
    link = step_ok & good[:-1] & good[1:]
    # a run starts at a good sample not linked to its predecessor
    start = good & np.r_[True, ~link]
    end = good & np.r_[~link, True]
    return [
        np.arange(a, b + 1) for a, b in zip(np.flatnonzero(start), np.flatnonzero(end), strict=True)
    ]


def off_beam_mask(ds, radius_rad: float) -> np.ndarray:
    """True where a sample is unflagged and further than ``radius_rad`` from the beam centre."""
    a = ds.attrs
    x, y = ds.x_t.values, ds.y_t.values
    far = np.hypot(x - a["x_star_nominal"], y - a["y_star_nominal"]) > radius_rad
    return far & (ds.flags.values == 0)


def welch_spectrum(ds, radius_rad: float, chunk_samples: int | None = None) -> WelchSpectrum:
    """The Welch periodogram of one TOD Dataset's off-beam samples (module docstring).

    Parameters
    ----------
    ds : xarray.Dataset
        A TOD (``time_s``, ``x_t``, ``y_t``, ``total_mk``, ``flags``; attribute
        ``sample_rate_hz``).
    radius_rad : float
        Off-beam radius from the nominal beam centre (direction cosines).
    chunk_samples : int, optional
        L; default the median run length (at most :data:`MAX_CHUNK`).

    Returns
    -------
    WelchSpectrum
        The averaged periodogram.

    Raises
    ------
    BeamInferError
        Without a sample rate, or when no run of off-beam samples is long enough.
    """
    rate = float(ds.attrs.get("sample_rate_hz", 0.0) or 0.0)
    if not rate > 0:
        raise BeamInferError("the TOD has no 'sample_rate_hz' attribute > 0, which the noise needs")
    t = ds.time_s.values
    order = np.argsort(t, kind="stable")
    t = t[order]
    good = off_beam_mask(ds, radius_rad)[order]
    v = ds.total_mk.values[order]
    pieces = runs(t, good, 1.0 / rate)
    lengths = np.array([p.size for p in pieces], dtype=int)
    if chunk_samples is None:
        long_enough = lengths[lengths >= MIN_CHUNK]
        if long_enough.size == 0:
            raise BeamInferError(
                f"no run of {MIN_CHUNK} consecutive off-beam, unflagged samples in the TOD: "
                "no periodogram can be made (a smaller --radius-arcmin?)"
            )
        chunk_samples = int(min(MAX_CHUNK, np.median(long_enough)))
    n = int(chunk_samples)
    if n < MIN_CHUNK:
        raise BeamInferError(f"a chunk of {n} samples is shorter than {MIN_CHUNK}")
    chunks = [v[p[k * n : (k + 1) * n]] for p in pieces for k in range(p.size // n)]
    if not chunks:
        raise BeamInferError(f"no run of {n} consecutive off-beam, unflagged samples")
    x = np.array(chunks)
    x -= x.mean(axis=1, keepdims=True)
    w = np.hanning(n + 2)[1:-1]  # no zero end points
    s2 = float(np.sum(w * w))
    spec = 2.0 * np.abs(np.fft.rfft(x * w, axis=1)) ** 2 / (rate * s2)
    freq = np.fft.rfftfreq(n, 1.0 / rate)
    stop = freq.size - 1 if n % 2 == 0 else freq.size  # the Nyquist bin is real: dof 1
    span = float(t[-1] - t[0]) if t.size > 1 else n / rate
    return WelchSpectrum(
        freq_hz=freq[FIRST_BIN:stop],
        power_mk2_s=spec.mean(axis=0)[FIRST_BIN:stop],
        n_chunks=len(chunks),
        chunk_samples=n,
        sample_rate_hz=rate,
        f_min_hz=1.0 / max(span, 1.0 / rate),
        radius_rad=float(radius_rad),
        n_samples=len(chunks) * n,
        n_masked=int((~good).sum()),
        taper_dof_factor=n * float(np.sum(w**4)) / s2**2,
    )
