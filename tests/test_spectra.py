"""PLD spectrum, averaging over fibers of different length, and the α fit (the automatic
range of shapes.fit_spectrum, the fit over a given range of spectra.fit_alpha)."""

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fiberlab.modes import clamped_roots
from fiberlab.shapes import fit_spectrum
from fiberlab.spectra import (
    average_spectrum,
    fit_alpha,
    pld_spectrum,
    random_pld_amplitudes,
)


def test_pld_sums_to_mean_square():
    q, z = pld_spectrum(0.01, 2e-4, 2.0, 0, 299)
    assert z.sum() / 2e-4**2 == pytest.approx(0.996, abs=5e-4)  # physics.md §2
    q, z = pld_spectrum(0.01, 2e-4, 2.0, 0, 200_000)
    assert z.sum() == pytest.approx(2e-4**2, rel=1e-5)
    q, z = pld_spectrum(0.01, 2e-4, 5.0, 3, 5000)
    assert z.sum() == pytest.approx(2e-4**2, rel=1e-9)


def test_pld_is_a_power_law_in_its_mode_label_on_the_exact_roots():
    """The default q are the clamped roots β_k/L (what shapes are projected on and the
    simulated stacks are built on); z is a power law in the label (k + 3/2)π/L, which
    exact_q=False returns, and the same z either way."""
    q, z = pld_spectrum(0.02, 1e-4, 3.3, 0, 99)
    np.testing.assert_allclose(q * 0.02, clamped_roots(100), rtol=1e-15)
    qa, za = pld_spectrum(0.02, 1e-4, 3.3, 0, 99, exact_q=False)
    np.testing.assert_allclose(qa * 0.02, (np.arange(100) + 1.5) * np.pi)
    np.testing.assert_array_equal(za, z)
    slope = np.diff(np.log(z)) / np.diff(np.log(qa))
    np.testing.assert_allclose(slope, -3.3, rtol=1e-12)
    # on the roots the law bends only where they leave their asymptote: the first pair of
    # modes (β_0 = 4.730 against 1.5π = 4.712), 0.76 % in the log slope, then 3e-4, 1.3e-5
    exact = np.diff(np.log(z)) / np.diff(np.log(q))
    dev = np.abs(exact / -3.3 - 1)
    assert 7e-3 < dev[0] < 8e-3 and 2e-4 < dev[1] < 4e-4 and dev[2] < 2e-5
    assert dev[4:].max() < 1e-7


@pytest.mark.parametrize("alpha", [1.0, 0.5, np.nan])
def test_pld_rejects_non_normalisable_alpha(alpha):
    with pytest.raises(ValueError, match="alpha"):
        pld_spectrum(0.01, 1e-4, alpha, 0, 10)


def _modes_table(amplitudes, lengths):
    rows = []
    for i, (a, L) in enumerate(zip(amplitudes, lengths, strict=True)):
        k = np.arange(a.size)
        rows.append(
            pd.DataFrame(
                {"fiber": i, "k": k, "q_per_m": clamped_roots(a.size) / L, "amplitude_m": a}
            )
        )
    return pd.concat(rows, ignore_index=True)


def test_average_counts_each_fiber_once_per_bin_and_gives_sem():
    a = np.array([[1.0, 2.0, 3.0], [3.0, 2.0, 1.0]])
    spec = average_spectrum(_modes_table(a, [1.0, 1.0]))
    np.testing.assert_allclose(spec["z_m2"], [5.0, 4.0, 5.0])
    np.testing.assert_array_equal(spec["n_fibers"], [2, 2, 2])
    np.testing.assert_allclose(
        spec["z_stderr_m2"],
        [np.std([1, 9], ddof=1) / np.sqrt(2), 0.0, np.std([9, 1], ddof=1) / np.sqrt(2)],
    )
    np.testing.assert_allclose(spec["q_per_m"], clamped_roots(3))


def test_average_bins_fibers_of_different_lengths():
    rng = np.random.default_rng(2)
    lengths = rng.uniform(0.008, 0.012, 40)
    amps = []
    for L in lengths:
        q, z = pld_spectrum(L, 1e-4, 3.0, 0, 59)
        # variance depends on q only: z(q) = A q^-3 for every fiber
        amps.append(np.sqrt(2e-15 * (clamped_roots(60) / L) ** -3.0) * rng.choice([-1, 1], 60))
    spec = average_spectrum(_modes_table(amps, lengths))
    assert spec["n_fibers"].sum() <= 40 * 60
    # bins every fiber reaches (the shortest q_max belongs to the longest fiber)
    inner = spec[(spec["q_per_m"] < 0.9 * clamped_roots(60)[-1] / lengths.max())].iloc[2:]
    np.testing.assert_allclose(inner["z_m2"], 2e-15 * inner["q_per_m"] ** -3.0, rtol=0.15)
    assert (inner["n_fibers"] >= 20).all()


@pytest.mark.parametrize("alpha", [2.0, 3.5, 5.0])
def test_alpha_fit_recovers_the_exponent_with_an_honest_error(alpha):
    rng = np.random.default_rng(int(alpha * 10))
    L, n_fibers = 0.01, 30
    q, z = pld_spectrum(L, 1e-4, alpha, 0, 39, exact_q=True)
    a = random_pld_amplitudes(z, n_fibers, rng)
    fit = fit_spectrum(_modes_table(a, [L] * n_fibers), n_boot=100, rng=1)
    assert fit.ok
    # the estimate is within 3 bootstrap standard errors, and the error is sensible
    assert abs(fit.alpha - alpha) < 3 * fit.alpha_stderr
    assert 0.005 < fit.alpha_stderr < 0.2
    assert fit.n_points >= 30
    assert fit.zeta_rms_m == pytest.approx(np.sqrt(z.sum()), rel=0.2)


def test_alpha_fit_honours_range_and_floor():
    rng = np.random.default_rng(7)
    L = 0.01
    q, z = pld_spectrum(L, 1e-4, 4.0, 0, 59, exact_q=True)
    floor = z[25]
    a = random_pld_amplitudes(z + floor, 40, rng)  # a white noise floor under the signal
    table = _modes_table(a, [L] * 40).assign(floor_m2=floor)
    fit = fit_spectrum(table, n_boot=0)
    assert fit.q_max_per_m < q[25]  # stays 10× above the floor
    assert fit.alpha == pytest.approx(4.0, abs=0.25)
    manual = fit_alpha(table, q_range=(q[2], q[10]), n_boot=0)
    assert manual.n_points == 9
    assert manual.spectrum["in_fit"].sum() == 9
    # the automatic range is the one rule of fit_spectrum: fit_alpha needs a range
    with pytest.raises(TypeError, match="q_range"):
        fit_alpha(table, n_boot=0)
    same = fit_alpha(table, q_range=(fit.q_min_per_m, fit.q_max_per_m), n_boot=0)
    assert same.alpha == fit.alpha and same.n_points == fit.n_points
    with pytest.raises(ValueError):
        fit_alpha(table, q_range=(q[10], q[2]))


def test_automatic_range_is_the_longest_clean_run_not_the_first():
    # a spectrum with one dip under the floor right after its maximum: the old rule of
    # spectra (stop at the first bin under the floor) kept 3 bins, the longest run has 26
    rng = np.random.default_rng(3)
    L = 0.01
    q, z = pld_spectrum(L, 1e-4, 3.0, 0, 29, exact_q=True)
    a = random_pld_amplitudes(z, 40, rng)
    table = _modes_table(a, [L] * 40)
    floor = np.where(table["k"].to_numpy() == 3, 10 * z[3], 1e-3 * z[-1])
    fit = fit_spectrum(table.assign(floor_m2=floor), n_boot=0)
    assert fit.q_min_per_m > q[3] and fit.n_points >= 20
    assert fit.alpha == pytest.approx(3.0, abs=0.2)


@settings(max_examples=20, deadline=None)
@given(scale=st.floats(1e-3, 1e3), seed=st.integers(0, 1000))
def test_alpha_is_invariant_to_amplitude_units(scale, seed):
    rng = np.random.default_rng(seed)
    q, z = pld_spectrum(0.01, 1e-4, 3.0, 0, 29, exact_q=True)
    a = random_pld_amplitudes(z, 8, rng)
    f1 = fit_spectrum(_modes_table(a, [0.01] * 8), n_boot=0)
    f2 = fit_spectrum(_modes_table(a * scale, [0.01] * 8), n_boot=0)
    assert f2.alpha == pytest.approx(f1.alpha, abs=1e-6)


def test_average_rejects_bad_tables():
    with pytest.raises(ValueError, match="columns"):
        average_spectrum(pd.DataFrame({"fiber": [0]}))
    with pytest.raises(ValueError, match="empty"):
        average_spectrum(pd.DataFrame(columns=["fiber", "k", "q_per_m", "amplitude_m"]))
    with pytest.raises(ValueError):
        random_pld_amplitudes([-1.0], 3)


def test_floor_subtraction_removes_a_known_white_floor():
    rng = np.random.default_rng(11)
    L = 0.01
    q, z = pld_spectrum(L, 1e-4, 4.0, 0, 39, exact_q=True)
    floor = z[15]  # signal falls to the floor at mode 15
    a = random_pld_amplitudes(z + floor, 400, rng)
    table = _modes_table(a, [L] * 400)
    rng_fit = (q[0], q[25])  # well into the floor
    raw = fit_alpha(table, q_range=rng_fit, n_boot=0)
    sub = fit_alpha(table, q_range=rng_fit, n_boot=20, subtract_m2=floor, rng=0)
    assert abs(raw.alpha - 4.0) > 0.5  # the floor flattens the raw spectrum
    assert sub.alpha == pytest.approx(4.0, abs=0.15)
    assert "z_fit_m2" in sub.spectrum
    np.testing.assert_allclose(sub.spectrum["z_fit_m2"], sub.spectrum["z_m2"] - floor)
