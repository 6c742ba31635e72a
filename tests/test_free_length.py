"""Free-length consistency of oscillation κ (issue 29, item 6): a clamp that is not rigid makes
κ depend on the free length; the clamped law with an offset, f0 ∝ (L + δ)^-2, finds δ and κ.

Recordings are synthetic tip traces (fiberlab.synth.recordings) of one steel-ruler-like
cantilever (κ = 0.18 J·m, μ = 0.157 kg/m) at 120, 160 and 200 mm, fitted as the pipeline fits
them; their κ is computed with the *measured* free length L while the beam rings as L + δ.

Run as a script (``python tests/test_free_length.py``) it prints the two tables of
docs/mechanics.md: how often a rigid clamp is taken for an offset and how the offset law's κ
error covers the truth (2000 samples per case), and how wrong the offset law is for a tip mass.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.optimize import brentq

from fiberlab.errors import StageError
from fiberlab.oscillation import (
    combine_recordings,
    fit_damped_sinusoid,
    free_length_test,
    kappa_from_oscillation,
)
from fiberlab.synth.recordings import oscillation_trace
from fiberlab.theory import CANTILEVER_BETA1, frequency_from_kappa

KAPPA, MU = 0.18, 0.157  # J·m, kg/m (a steel ruler, as in the issue)
LENGTHS = (0.12, 0.16, 0.20)


def _recording(L, delta, seed, *, name=None, length_stderr_m=0.0, measured_L=None):
    """κ of one synthetic recording of the ruler at free length L ringing as L + δ."""
    f0 = float(frequency_from_kappa(KAPPA, linear_density=MU, length=L + delta))
    tr = oscillation_trace(f0_Hz=f0, damping_ratio=0.01, n_periods=20,
                           sample_rate_Hz=50 * f0, noise_fraction=0.02, seed=seed)  # fmt: skip
    fit = fit_damped_sinusoid(tr.time_s, tr.position_m)
    return kappa_from_oscillation(
        fit, linear_density_kg_per_m=MU, length_m=measured_L or L,
        length_stderr_m=length_stderr_m, name=name or f"ruler_{L * 1e3:.0f}mm_{seed}.csv",
    )  # fmt: skip


def _sample(delta, seed, lengths=LENGTHS, per_length=2, **kw):
    return [_recording(L, delta, 100 * seed + 10 * i + j, **kw)
            for i, L in enumerate(lengths) for j in range(per_length)]  # fmt: skip


def test_a_clamp_offset_is_found_and_its_kappa_used():
    delta = 0.005
    recs = _sample(delta, seed=1)
    k = combine_recordings(recs)
    t = k.free_length
    assert k.method == "clamp offset" and t.significant and t.p_value < 1e-6
    assert abs(t.offset_m - delta) < 2 * t.offset_stderr_m
    assert abs(k.kappa_J_m - KAPPA) < 2 * k.kappa_stderr_J_m
    assert k.offset_m == t.offset_m and k.kappa_J_m == t.kappa_J_m
    assert t.lengths_m == LENGTHS and t.n == 6
    # κ per length rises with L as (L/(L + δ))⁴: what the sample used to average away
    ratio = np.array(t.kappa_by_length_J_m) / KAPPA
    np.testing.assert_allclose(ratio, (np.array(LENGTHS) / (np.array(LENGTHS) + delta)) ** 4,
                               rtol=1e-3)  # fmt: skip
    assert abs(k.replicates.value - KAPPA) > 5 * k.replicates.stderr
    (text,) = k.warnings
    assert "κ depends on the free length" in text and "clamp offset δ = " in text
    assert "at 120 mm" in text and "at 200 mm" in text
    assert k.kappa_estimate().kappa_J_m == k.kappa_J_m


def test_offset_and_kappa_errors_cover_the_truth():
    # 30 samples of 3 lengths x 2 recordings, δ = 3 mm: the stated errors are calibrated
    pulls_d, pulls_k = [], []
    for seed in range(30):
        t = free_length_test(_sample(0.003, seed=seed))
        assert t.significant
        pulls_d.append((t.offset_m - 0.003) / t.offset_stderr_m)
        pulls_k.append((t.kappa_J_m - KAPPA) / t.kappa_stderr_J_m)
    for pulls in (np.abs(pulls_d), np.abs(pulls_k)):
        assert np.mean(pulls < 1) >= 0.55
        assert np.mean(pulls < 2) >= 0.85


def test_length_errors_widen_the_offset_error():
    recs = _sample(0.004, seed=3, length_stderr_m=5e-4)
    bare = _sample(0.004, seed=3)
    t, t0 = free_length_test(recs), free_length_test(bare)
    assert t.offset_stderr_m > 5 * t0.offset_stderr_m
    assert abs(t.offset_m - 0.004) < 2 * t.offset_stderr_m


def test_a_rigid_clamp_reports_that_the_lengths_agree():
    k = combine_recordings(_sample(0.0, seed=2))
    assert k.method == "weighted mean" and not k.free_length.significant
    assert abs(k.kappa_J_m - KAPPA) < 2 * k.kappa_stderr_J_m
    assert k.warnings == ()
    assert any(n.startswith("the free lengths agree") for n in k.notes)
    assert abs(k.free_length.offset_m) < 2 * k.free_length.offset_stderr_m


def test_a_rigid_clamp_is_rarely_taken_for_an_offset():
    # δ = 0: the test's false-alarm rate is its level (5 %); 40 samples allow up to 6
    hits = sum(free_length_test(_sample(0.0, seed=s, per_length=1)).significant
               for s in range(100, 140))  # fmt: skip
    assert hits <= 6


def _exact(L, f0, rel_err=1e-4, **kw):
    """κ of a recording whose fit gave ``f0`` ± ``rel_err`` (no trace: the fit is _FIT's)."""
    one = dataclasses.replace(_FIT, f0_Hz=f0, f0_stderr_Hz=rel_err * f0)
    return kappa_from_oscillation(one, linear_density_kg_per_m=MU, length_m=L, **kw)


_TRACE = oscillation_trace()
_FIT = fit_damped_sinusoid(_TRACE.time_s, _TRACE.position_m)


@pytest.mark.parametrize("n_lengths", [3, 6])
def test_lengths_misread_beyond_their_errors_are_scatter_not_an_offset(n_lengths):
    # δ = 0, but each length misread by up to ±1 mm and stated exact: the recordings scatter
    # about the line far beyond their errors; the test adds that scatter to the errors (as
    # combine_replicates does) and tests against Student's t, so a rigid clamp is still
    # taken for an offset at the test's level (5 %), not every time
    rng = np.random.default_rng(5)
    lengths = np.linspace(0.10, 0.20, n_lengths)
    hits, scattered, pulls = 0, 0, []
    for _ in range(300):
        recs = []
        for L in lengths:
            f0 = float(frequency_from_kappa(KAPPA, linear_density=MU, length=L))
            rel = 1e-4 * rng.uniform(0.5, 2.0)
            recs.append(_exact(L + rng.uniform(-1e-3, 1e-3), f0 * (1 + rel * rng.normal()), rel))
        t = free_length_test(recs)
        hits += t.significant
        scattered += t.scattered and t.chi2_reduced > 10
        pulls.append(abs(t.kappa_J_m - KAPPA) / t.kappa_stderr_J_m)
    assert scattered >= 270
    assert hits <= 30
    # the offset law's κ error covers the truth as combine_replicates' does (≥ 67 % at 1σ)
    assert np.mean(np.array(pulls) < 1) >= 0.62


def test_two_recordings_at_two_lengths_determine_the_offset_exactly():
    recs = [_recording(L, 0.006, seed=7) for L in (0.12, 0.20)]
    t = free_length_test(recs)
    assert np.isnan(t.chi2_reduced) and t.n == 2
    assert t.significant and abs(t.offset_m - 0.006) < 2 * t.offset_stderr_m


def test_one_length_has_no_free_length_test_and_withheld_recordings_are_named():
    recs = [_recording(0.16, 0.0, seed=s, name=f"r{s}.csv") for s in range(3)]
    bad = dataclasses.replace(recs[0], name="nyquist.csv", withheld="f_d did not move")
    k = combine_recordings([*recs, bad])
    assert k.free_length is None and k.n == 3
    assert k.withheld == (("nyquist.csv", "f_d did not move"),)
    assert any("nyquist.csv" in w and "withheld" in w for w in k.warnings)
    with pytest.raises(StageError, match="nyquist.csv: f_d did not move"):
        combine_recordings([bad])
    with pytest.raises(ValueError, match="two or more free lengths"):
        free_length_test(recs)
    with pytest.raises(ValueError, match="CantileverKappa"):
        combine_recordings([1.0])


def test_recordings_combine_as_replicates_with_the_density_error_once():
    # μ's error is common to the recordings: it must not shrink as 1/√n
    f0 = float(frequency_from_kappa(KAPPA, linear_density=MU, length=0.16))
    recs = [_exact(0.16, f0 * (1 + 1e-4 * i), linear_density_stderr_kg_per_m=0.01 * MU)
            for i in range(4)]  # fmt: skip
    k = combine_recordings(recs)
    assert k.kappa_stderr_J_m >= 0.01 * k.kappa_J_m
    assert k.kappa_stderr_J_m == pytest.approx(
        np.hypot(k.replicates.stderr, 0.01 * k.replicates.value), rel=1e-12
    )


# ------------------------------------------------------------------ a tip mass is another model


def tip_mass_frequency(L, tip_mass_kg):
    """First frequency of a clamped beam with a point mass at its tip (exact): β from
    1 + cos β cosh β + (M/μL) β (cos β sinh β − sin β cosh β) = 0, f0 = β²/(2π L²) √(κ/μ)."""
    r = tip_mass_kg / (MU * L)

    def g(b):
        c, s, ch, sh = np.cos(b), np.sin(b), np.cosh(b), np.sinh(b)
        return 1 + c * ch + r * b * (c * sh - s * ch)

    beta = brentq(g, 0.2, CANTILEVER_BETA1 + 1e-12)
    return beta**2 / (2 * np.pi * L**2) * np.sqrt(KAPPA / MU)


def tip_mass_table(masses_kg=(0.5e-3, 2e-3, 5e-3, 10e-3), lengths=LENGTHS):
    """(M, M/μL range, κ_app/κ − 1 range, δ-law κ/κ − 1, δ, χ²_red) from exact tip-mass
    frequencies with 0.01 % f0 errors (the offset law fitted to a tip mass)."""
    rows = []
    for M in masses_kg:
        recs = [_exact(L, tip_mass_frequency(L, M)) for L in lengths]
        t = free_length_test(recs)
        app = [r.kappa_J_m / KAPPA - 1 for r in recs]
        rows.append((M, M / (MU * lengths[0]), M / (MU * lengths[-1]), app[0], app[-1],
                     t.kappa_J_m / KAPPA - 1, t.offset_m, t.chi2_reduced))  # fmt: skip
    return rows


def test_the_offset_law_absorbs_a_light_tip_mass_only():
    rows = {round(r[0] * 1e3, 1): r for r in tip_mass_table()}
    # M/μL ≤ 0.03: the offset law's κ is within 0.5 % although each length is 6–10 % low
    light = rows[0.5]
    assert abs(light[5]) < 0.005 and light[3] < -0.05
    # M/μL 0.16–0.53: the offset law is 10–26 % low, and its χ² says it does not fit
    for m in (5.0, 10.0):
        assert rows[m][5] < -0.1 and rows[m][7] > 100
    # and the combination says so instead of printing the offset's κ as the truth
    recs = [_exact(L, tip_mass_frequency(L, 5e-3)) for L in LENGTHS]
    (text,) = combine_recordings(recs).warnings
    assert "does not describe them" in text and "tip mass" in text


def calibration_table(n_sets=2000, seed=0):
    """(case, rate at which a rigid clamp is taken for an offset, share of the offset law's κ
    within ±1σ / ±2σ of the truth) over ``n_sets`` samples of exact-f0 recordings, δ = 0,
    f0 errors 0.5–2 × 1e-4 (stated), each f0 drawn with its error."""
    rng = np.random.default_rng(seed)
    cases = {
        "3 lengths × 2 recordings, lengths exact": (np.repeat(LENGTHS, 2), 0.0),
        "6 lengths 100–200 mm, each misread by up to ±1 mm (not stated)":
            (np.linspace(0.10, 0.20, 6), 1e-3),
        "3 lengths 100, 140, 200 mm, each misread by up to ±1 mm (not stated)":
            (np.array([0.10, 0.14, 0.20]), 1e-3),
    }  # fmt: skip
    rows = []
    for case, (lengths, misread) in cases.items():
        hits, pulls = 0, []
        for _ in range(n_sets):
            recs = []
            for L in lengths:
                f0 = float(frequency_from_kappa(KAPPA, linear_density=MU, length=L))
                rel = 1e-4 * rng.uniform(0.5, 2.0)
                measured = L + rng.uniform(-misread, misread)
                recs.append(_exact(measured, f0 * (1 + rel * rng.normal()), rel))
            t = free_length_test(recs)
            hits += t.significant
            pulls.append(abs(t.kappa_J_m - KAPPA) / t.kappa_stderr_J_m)
        pulls = np.array(pulls)
        rows.append((case, hits / n_sets, np.mean(pulls < 1), np.mean(pulls < 2)))
    return rows


if __name__ == "__main__":
    print("| recordings (δ = 0) | taken for an offset | offset law's κ within ±1σ | ±2σ |")
    print("|---|---|---|---|")
    for case, rate, c1, c2 in calibration_table():
        print(f"| {case} | {100 * rate:.1f} % | {100 * c1:.0f} % | {100 * c2:.0f} % |")
    print()
    print("| M (g) | M/μL | κ_app/κ − 1 per length | offset law: κ/κ − 1 | δ (mm) | χ²_red |")
    print("|---|---|---|---|---|---|")
    for M, r0, r1, a0, a1, dk, d, chi2 in tip_mass_table():
        print(f"| {M * 1e3:g} | {r0:.3f}–{r1:.3f} | {a0:+.3f} … {a1:+.3f} | {dk:+.4f} | "
              f"{d * 1e3:.1f} | {chi2:.3g} |")


def test_length_errors_weigh_recordings_at_nearly_one_length():
    # δ = 0, recordings at 20.0, 20.2 and 20.4 mm whose lengths are read ± 0.2 mm: the line
    # fitted through them has a poorly known slope, and the length errors were weighed with
    # it (a low slope shrank them): 33 of these 400 samples were false alarms at the 5 % level,
    # 17 with b ≈ y/L
    rng = np.random.default_rng(3)
    lengths, sL, rel = (0.020, 0.0202, 0.0204), 2e-4, 1e-3
    hits = 0
    for _ in range(400):
        recs = []
        for L in lengths:
            f0 = float(frequency_from_kappa(KAPPA, linear_density=MU, length=L + sL * rng.normal()))
            recs.append(_exact(L, f0 * (1 + rel * rng.normal()), rel, length_stderr_m=sL))
        hits += free_length_test(recs).significant
    assert hits <= 30, hits  # 7.5 % (with b ≈ y/L)
