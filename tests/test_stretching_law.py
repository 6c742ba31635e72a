"""The stretching law settled (issue 31 item 1): the extensible rod with a stress-free
reference shape (c′ = 0, the modes relax under f̂ = f (1 + f/μ0)) against the exact
discrete elastica, the paper's printed form kept as ``law="paper"``, and the
polypropylene-like sample whose zero-load row used to decide κ by its leverage."""

from __future__ import annotations

import os

import numpy as np
import pytest

from fiberlab.centerline import extract_centerlines
from fiberlab.config import parse_sample_config
from fiberlab.errors import ConfigError
from fiberlab.io.images import read_image
from fiberlab.modes import clamped_roots
from fiberlab.shapes import fiber_modes
from fiberlab.stretching import (
    ReferenceShape,
    fit_stretching,
    stretching_curve,
    summarize_stretching,
)
from fiberlab.synth.elastica import PP_LIKE, elastica_stretching_log, polypropylene_like_fiber
from fiberlab.synth.recordings import random_reference_shape
from fiberlab.theory import STRETCHING_LAWS, stretching_law, stretching_law_modes

# the benchmark case of issue 31: chord 5 mm, κ/μ0 = 3.7e-9 m², 20 modes, rms slope 0.05
CHORD, KAPPA, MU0 = 0.005, 7.4e-9, 2.0
FORCES = np.geomspace(1e-8, 0.06, 40)


def _exact_log(seed):
    shape = random_reference_shape(chord_m=CHORD, n_modes=20, rms_slope=0.05, seed=seed)
    log = elastica_stretching_log(shape.a_m, CHORD, kappa_J_m=KAPPA, mu0_N=MU0, force_N=FORCES)
    # the fit sees the true shape with the elastica's own rest length
    return log, ReferenceShape(log.attrs["contour_length_m"], shape.q_per_m, shape.a_m)


@pytest.mark.parametrize("seed", [3, 11])
@pytest.mark.parametrize("fit_offset", [False, True])
def test_exact_elastica_gives_kappa_within_1pc_and_mu0_within_half_a_pc(seed, fit_offset):
    # the law c′ = 1/2 gave κ 0.80 and 0.57 of the truth here with the offset fixed; the
    # paper's c′ = 1 gives 0.55 and 0.36 (docs/mechanics.md)
    log, ref = _exact_log(seed)
    fit = fit_stretching(log.length_m, log.force_N, shape=ref, fit_offset=fit_offset)
    assert fit.withheld is None and fit.law == "rod" and fit.frame == "arc"
    assert fit.kappa_J_m == pytest.approx(KAPPA, rel=0.01)
    assert fit.mu0_N == pytest.approx(MU0, rel=0.005)
    paper = fit_stretching(log.length_m, log.force_N, shape=ref, fit_offset=fit_offset,
                           law="paper", force_noise="none")  # fmt: skip
    if not fit_offset:
        assert abs(paper.kappa_J_m / KAPPA - 1) > 0.3


@pytest.mark.parametrize("seed", [3, 11])
def test_rod_law_follows_the_exact_elastica_to_half_a_percent_of_the_deficit(seed):
    log, ref = _exact_log(seed)
    f = np.r_[0.0, FORCES]
    exact = np.r_[CHORD, log["length_true_m"]] / ref.contour_length_m
    deficit = 1 - exact[0]
    dev = {
        (law, frame): np.max(np.abs(stretching_curve(f, kappa_J_m=KAPPA, mu0_N=MU0, shape=ref,
                                                     law=law, frame=frame) - exact)) / deficit
        for law, frame in (("rod", "arc"), ("rod", "chord"), ("paper", "chord"))
    }  # fmt: skip
    assert dev["rod", "arc"] < 0.005
    assert dev["rod", "chord"] > 2 * dev["rod", "arc"]  # the arc frame earns its place
    assert dev["paper", "chord"] > 0.05


def test_paper_law_is_the_printed_formula():
    q = clamped_roots(6) / 0.004
    a = np.array([40e-6, 25e-6, 10e-6, 6e-6, 3e-6, 2e-6])
    f = np.array([0.0, 1e-6, 1e-4, 1e-2])
    kappa, mu0 = 2e-9, 0.5
    t = f[:, None] / kappa + q**2
    w = q**6 * a**2
    printed = (1 + f / mu0 - 0.5 * (1 + 2 * f / mu0) * (w / t**2).sum(1)
               + kappa / mu0 * (w / t).sum(1))  # fmt: skip
    got = stretching_law(f, kappa=kappa, mu0=mu0, q=q, a=a, law="paper")
    np.testing.assert_allclose(got, printed, rtol=1e-14)
    # the rod: no κ/μ0 term, and the modes relax under f̂ = f (1 + f/μ0)
    fh = f * (1 + f / mu0)
    th = fh[:, None] / kappa + q**2
    rod = 1 + f / mu0 - 0.5 * (1 + 2 * f / mu0) * (w / th**2).sum(1)
    np.testing.assert_allclose(stretching_law(f, kappa=kappa, mu0=mu0, q=q, a=a), rod,
                               rtol=1e-14)  # fmt: skip
    assert set(STRETCHING_LAWS) == {"rod", "paper"}
    with pytest.raises(ValueError, match="law"):
        stretching_law(f, kappa=kappa, mu0=mu0, q=q, a=a, law="half")


def test_unloaded_length_does_not_depend_on_mu0():
    # nothing is stressed at f = 0: L(0)/L0 is the geometric deficit alone, whatever μ0
    shape = random_reference_shape(chord_m=CHORD, n_modes=20, rms_slope=0.05, seed=3)
    rod = [stretching_curve(0.0, kappa_J_m=KAPPA, mu0_N=m, shape=shape)[0] for m in (0.01, 1e6)]
    assert rod[0] == rod[1]
    paper = [stretching_curve(0.0, kappa_J_m=KAPPA, mu0_N=m, shape=shape, law="paper")[0]
             for m in (0.01, 1e6)]  # fmt: skip
    assert abs(paper[0] - paper[1]) > 1e-3


@pytest.mark.parametrize("law", ["rod", "paper"])
def test_law_derivatives_in_force_match_finite_differences(law):
    # the fit's foot points use d(L/L0)/df and d²(L/L0)/df²
    shape = random_reference_shape(seed=4)
    q2, w = shape.q_per_m**2, shape.q_per_m**6 * shape.a_m**2
    f = np.geomspace(1e-9, 1e-2, 12)
    kw = dict(kappa=3e-12, mu0=0.2, q2=q2, w=w, law=law)
    _, d1, d2 = stretching_law_modes(f, derivative=2, **kw)
    h = 1e-5 * f
    up, dn = stretching_law_modes(f + h, **kw), stretching_law_modes(f - h, **kw)
    np.testing.assert_allclose(d1, (up - dn) / (2 * h), rtol=1e-6)
    _, u1 = stretching_law_modes(f + h, derivative=1, **kw)
    _, l1 = stretching_law_modes(f - h, derivative=1, **kw)
    # (at 1e-2 N the difference of two slopes ≈ 1/μ0 loses digits: 8e-5 there)
    np.testing.assert_allclose(d2, (u1 - l1) / (2 * h), rtol=2e-4)


# ----------------------------------------------------------------------------- PP-like


def _reference_from_photo(photo, tmp_path):
    """The reference shape as ``fiberlab run`` takes it from a photo (written, read back)."""
    image, _ = read_image(photo.save(os.path.join(tmp_path, "reference.png")))
    lines, _ = extract_centerlines(image, polarity="dark", passes=2)
    assert len(lines) == 1
    fm = fiber_modes(np.asarray(lines[0].points_px), lines[0].sigma_px, photo.pixel_size_m,
                     ends="clamped")  # fmt: skip
    return ReferenceShape.from_modes(fm)


def test_polypropylene_like_sample_gives_kappa_within_5pc(tmp_path):
    # issue 31's sample (two 40 mm fibers, photos at 20 µm/px, a zero-load row and 25 forces
    # 1e-6 – 0.05 N with 2e-7 N of noise, exact elastica): the old fit gave κ 0.86–1.50
    fits = []
    for seed in (0, 1):
        photo, log, _ = polypropylene_like_fiber(seed)
        ref = _reference_from_photo(photo, tmp_path)
        fits.append(fit_stretching(log.length_m, log.force_N, shape=ref, name=f"f{seed}"))
    s = summarize_stretching(fits)
    k_true = PP_LIKE["kappa_J_m"]
    assert abs(s.kappa_J_m / k_true - 1) < max(0.05, s.kappa_stderr_J_m / k_true)
    assert s.mu0_N == pytest.approx(PP_LIKE["mu0_N"], rel=0.005)
    for ft in fits:  # each fiber within 2σ of the truth
        assert abs(ft.kappa_J_m - k_true) < 2 * ft.kappa_stderr_J_m


def test_a_zero_load_row_read_as_noise_does_not_decide_kappa():
    # fiber 3 of the sample: the zero-load row reads 4.1e-7 N (noise, the fiber is slack),
    # and the length climbs 0.14 mm to the next row, 1e-6 N; fitted with forces taken as
    # exact, κ is 1.35x the truth (0.96 ± 0.05 with errors in both variables)
    _, log, truth = polypropylene_like_fiber(3)
    assert log.force_N[0] > 2 * PP_LIKE["force_noise_N"] and log.force_true_N[0] == 0.0
    k_true = PP_LIKE["kappa_J_m"]
    with_row = fit_stretching(log.length_m, log.force_N, shape=truth)
    without = fit_stretching(log.length_m[1:], log.force_N[1:], shape=truth)
    assert abs(with_row.kappa_J_m / without.kappa_J_m - 1) < 0.05
    assert abs(with_row.kappa_J_m - k_true) < 2 * with_row.kappa_stderr_J_m
    assert with_row.force_noise_N == pytest.approx(PP_LIKE["force_noise_N"], rel=0.6)
    exact_forces = fit_stretching(log.length_m, log.force_N, shape=truth, force_noise="none")
    assert exact_forces.kappa_J_m / k_true > 1.2


def test_sample_toml_chooses_the_law():
    assert parse_sample_config({}).get("stretching", "law") == "rod"
    assert parse_sample_config({"stretching": {"law": "paper"}}).get("stretching", "law") \
        == "paper"  # fmt: skip
    with pytest.raises(ConfigError, match="law"):
        parse_sample_config({"stretching": {"law": "kabla"}})
