"""Seed averages of SMD runs and their comparison with the single-mode-disorder integral."""

import numpy as np
import pandas as pd
import pytest

from fiberlab.sim.analysis import on_common_grid, smd_seed_average
from fiberlab.theory import p_smd_2d


def _run(d, P, status=None):
    return pd.DataFrame(dict(d=d, P2d=P, status=status or ["converged"] * len(d)))


def test_on_common_grid_is_zero_before_contact_and_nan_beyond_the_last_step():
    x = np.array([1.5, 1.0, 0.5])
    P = np.array([0.0, 2.0, 6.0])
    out = on_common_grid(x, P, np.ones(3, bool), [2.0, 1.5, 1.25, 0.75, 0.5, 0.25])
    np.testing.assert_allclose(out[:5], [0.0, 0.0, 1.0, 4.0, 6.0])
    assert np.isnan(out[5])
    # an unconverged step is left out, not interpolated through
    out = on_common_grid(x, P, np.array([True, False, True]), [1.0])
    assert out[0] == pytest.approx(3.0)


def test_seed_average_of_runs_on_the_integral_has_ratio_one():
    A, kappa, lam = 1.0, 2000.0, 50.0
    tables = []
    for d_end in (0.3, 0.2, 0.1, 0.1):  # seeds reach different depths
        d = np.geomspace(1.9, d_end, 60)
        tables.append(_run(d, p_smd_2d(d, kappa=kappa, wavelength=lam, D0=A)))
    avg = smd_seed_average(tables, amplitude=A, kappa=kappa, wavelength=lam)
    reached = avg["r"] <= 1.8
    # linear interpolation between steps: within 0.3 % of the integral, 1 % near contact
    # where it curves as (2 − r)^(3/2)
    np.testing.assert_allclose(avg.loc[avg["r"] <= 1.4, "ratio"], 1.0, rtol=3e-3)
    np.testing.assert_allclose(avg.loc[reached, "ratio"], 1.0, rtol=1e-2)
    assert avg.loc[avg["r"] == 0.12, "n_seeds"].item() == 2  # half of the seeds: still shown
    assert np.isfinite(avg.loc[avg["r"] == 0.12, "ratio"].item())


def test_seed_average_hides_rows_reached_by_fewer_than_half_the_seeds():
    d = np.geomspace(1.9, 0.5, 20)
    deep = np.geomspace(1.9, 0.1, 40)
    P = lambda x: p_smd_2d(x, kappa=1.0, wavelength=1.0, D0=1.0)  # noqa: E731
    avg = smd_seed_average([_run(d, P(d)), _run(d, P(d)), _run(deep, P(deep))],
                           amplitude=1.0, kappa=1.0, wavelength=1.0)  # fmt: skip
    row = avg[avg["r"] == 0.3].iloc[0]
    assert row["n_seeds"] == 1 and np.isnan(row["ratio"])


@pytest.mark.slow
def test_smd_stacks_with_the_papers_wavelength_spread_follow_the_integral_without_fit():
    # Covered by benchmarks/sim_smd.py (docs/sim_smd.md; about 8 min on one core): 𝒩 = 16,
    # N_b = 500, λ = 50 σ, δλ/λ = 0.1, A = σ, seeds 0–7; the seed average was measured
    # within 0.92–1.01 of the integral for 0.25 ≤ d/A ≤ 0.9.
    from fiberlab.sim.protocol import Protocol, run_compression
    from fiberlab.sim.systems import smd_stack

    tables = []
    for seed in range(8):
        st = smd_stack(16, 500, n_waves=10, amplitude=1.0, seed=seed, wavelength_spread=0.1)
        tables.append(run_compression(st, Protocol(D_end_ratio=0.08, n_steps=40)))
    avg = smd_seed_average(tables, amplitude=1.0, kappa=2000.0, wavelength=50.0)
    bulk = avg[(avg["r"] >= 0.25) & (avg["r"] <= 0.9)]
    assert len(bulk) == 9
    assert np.all(np.abs(bulk["ratio"] - 1) < 0.10), bulk
    # first contact below the integral's d = 2A: (almost) no stress at d/A = 1.8
    assert avg.loc[avg["r"] == 1.8, "ratio"].item() < 0.05


def test_on_common_grid_unconverged_steps_are_unknown_not_zero():
    x = np.array([2.0, 1.6, 1.0, 0.5])
    P = np.array([0.0, 5.0, 15.0, 35.0])
    out = on_common_grid(x, P, np.array([False, False, True, True]), [2.5, 1.5, 1.0, 0.5])
    assert out[0] == 0.0 and np.isnan(out[1])
    np.testing.assert_allclose(out[2:], [15.0, 35.0])
    assert np.isnan(on_common_grid(x, P, np.zeros(4, bool), [1.0, 0.5])).all()


def test_interface_contacts_counts_touching_runs():
    """Two flat fibers one contact diameter apart touch everywhere (one contact); a fiber
    with two bumps down onto a flat one touches in two runs."""
    from fiberlab.sim.analysis import interface_contacts
    from fiberlab.sim.forces import CONTACT_DIAMETER

    nb, lx = 100, 100.0
    x = np.arange(nb, dtype=float)
    flat = np.stack([x, np.zeros(nb)], axis=1)
    pos = np.stack([flat, flat + [0.0, 1.0], flat + [0.0, 3.0]])
    t = interface_contacts(pos, lx)
    assert list(t["contacts"]) == [1, 0]
    assert t["touching_fraction"].tolist() == [1.0, 0.0]
    np.testing.assert_allclose(t["gap"], [1.0 - CONTACT_DIAMETER, 2.0 - CONTACT_DIAMETER])
    bumps = np.stack([x, 1.05 + 2.0 * (1 + np.cos(4 * np.pi * x / lx))], axis=1)
    t = interface_contacts(np.stack([flat, bumps]), lx)
    assert t["contacts"].iloc[0] == 2 and 0 < t["touching_fraction"].iloc[0] < 0.2
    # periodic in x: a run across the seam is one contact
    seam = np.stack([x, 1.05 + 2.0 * (1 - np.cos(2 * np.pi * x / lx))], axis=1)
    assert interface_contacts(np.stack([flat, seam]), lx)["contacts"].iloc[0] == 1
