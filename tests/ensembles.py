"""Small ensemble and campaign configurations shared by the workflow and infer tests."""

from __future__ import annotations

from helpers import MODELS

from beaminfer.products.calibration.config import EnsembleConfig

#: The 22-radiometer LFI focal plane shipped with the models.
LFI_PLANE = MODELS / "focalplanes" / "lfi.toml"

TINY_PRIORS = """
[priors]
sigma_median_arcmin = 14.0
sigma_log_sd = 0.05
centroid_sd_arcmin = 1.0
ln_r_sd = 0.15
r_k_log_sd = 0.1
"""


def tcp_cluster_in_this_process(n_workers: int, threads_per_worker: int = 1):
    """A LocalCluster whose workers are threads of this process, reachable over TCP on
    loopback (so that ``scheduler=ADDRESS`` and outside ``dask worker`` processes can
    join), its dashboard on a free port."""
    from distributed import LocalCluster

    return LocalCluster(
        n_workers=n_workers,
        threads_per_worker=threads_per_worker,
        processes=False,
        protocol="tcp",
        host="127.0.0.1",
        dashboard_address="127.0.0.1:0",
    )


def tiny_scenario() -> str:
    text = (MODELS / "paper_jupiter1_elliptical.toml").read_text()
    text = text.replace("patch_half_width_deg = 4.15", "patch_half_width_deg = 1.2")
    text = text.replace("\nr = 1.3", "\nr = 1.0")  # circular truth for the circular model
    assert "\nr = 1.0" in text
    return text + TINY_PRIORS


def tiny_validate_config(**kw) -> EnsembleConfig:
    base = dict(mode="sbc", model="circular", n_sims=4, chains=2, draws=50, warmup=50, n_ranks=19)
    base.update(kw)
    return EnsembleConfig(tiny_scenario(), **base)


def tiny_campaign_config(plane_text: str | None = None):
    from beaminfer.workflow.campaign.compute import CampaignConfig
    from beaminfer.workflow.campaign.engine import NutsSettings

    scen = (MODELS / "lfi_campaign.toml").read_text()
    scen = scen.replace('planets = ["jupiter", "saturn"]', 'planets = ["jupiter"]')
    scen = scen.replace("transits = [1, 2]", "transits = [1]")
    assert 'planets = ["jupiter"]' in scen and "transits = [1]" in scen
    return CampaignConfig(
        plane_text or LFI_PLANE.read_text(),
        scen,
        detectors=("LFI18M", "LFI18S", "LFI23M"),
        nuts=NutsSettings(2, 150, 150),
        seed=3,
        patch_sigmas=5.0,
        noise="white",  # the 1/f campaign: tests/workflow/test_campaign_tods.py
    )
