"""BeamModel composed of its three parts: beam family, pointing/smearing, noise likelihood."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import shared_transit

from beaminfer.beams import registry, shapelets, wings
from beaminfer.beams.family import BeamFamily
from beaminfer.config.scenario import Priors
from beaminfer.infer.params import BEAM_NAMES
from beaminfer.infer.pointing import PointingTransform


@pytest.mark.parametrize("kind", registry.KINDS)
def test_family_names_and_priors_of_every_kind(kind):
    fam = BeamFamily(kind)
    assert fam.names == BEAM_NAMES[kind]
    assert fam.order == registry.order_of(kind)
    mean, sd = fam.prior(Priors(centroid_x_star=0.01), 0.0, 0.02)
    assert set(fam.names) <= set(mean) == set(sd)
    assert mean["log_sigma"] == math.log(Priors().sigma_median_arcmin)
    assert mean["dx_arcmin"] == pytest.approx(0.01 * 60 * 180 / math.pi, rel=1e-12)
    assert mean["dy_arcmin"] == 0.0  # NaN centroid_y_star: centred on the nominal
    for name in shapelets.coefficient_names(fam.order):
        assert (mean[name], sd[name]) == (0.0, shapelets.prior_sd(name))
    assert all(sd[n] == 1.0 for n in wings.names_in(fam.names))
    assert bool(wings.names_in(fam.names)) == registry.has_wings(kind)


def test_pointing_transform_layout_prior_and_nodes():
    class Ring:
        n_rings = 3

    off = PointingTransform(pointing=True, smearing=True, smear_nodes_n=4, scale_arcmin=2.0)
    assert off.layout([Ring(), Ring()]) == [("offset_0", (3, 2)), ("offset_1", (3, 2))]
    mean, sd = off.prior((3, 2))
    assert np.all(mean == 0.0) and np.all(sd == 2.0)
    assert off.smear_nodes == (-0.375, -0.125, 0.125, 0.375)
    p = {"offset_1": np.ones((3, 2))}
    np.testing.assert_allclose(off.offsets(p, 1), math.pi / 180 / 60)
    plain = PointingTransform()
    assert plain.layout([Ring()]) == [] and plain.smear_nodes is None
    assert plain.offsets(p, 1) is None


def test_model_is_its_parts_composed(sim_dir):
    from beaminfer.formats.tod import load_transit
    from beaminfer.infer.models import BeamModel

    td = load_transit(shared_transit(sim_dir, "gaussian"))
    m = BeamModel("hermite3", [td], pointing=True)
    assert m.family == BeamFamily("hermite3") and m.beam_names == m.family.names
    assert m.transform == PointingTransform(True, False, 5, m.priors.pointing_scale_arcmin)
    names = [n for n, _ in m.layout()]
    assert names == [*m.family.names, "log_r_k", "offset_0"]
    assert m.likelihood.kind == m.noise == "white"
    assert m.noise_record() == m.likelihood.record()
    vec = m.initial_vector()
    got = np.asarray(m.data_residuals(vec))
    (mod,) = m.model_signal(vec)
    arr = m.arrays[0]
    want = (np.asarray(arr["obs"]) - np.asarray(mod)) / arr["sigma"]
    np.testing.assert_allclose(got, want, rtol=1e-12)
    mean, sd = m.prior_vectors()
    assert mean.size == sd.size == m.n_params
