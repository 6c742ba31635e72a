"""The intrinsic (tangent-angle) descriptor: known answers for steep and curled fibers."""

import numpy as np
import pytest

from fiberlab.intrinsic import bending_energy_ratio, intrinsic_frame, intrinsic_modes
from fiberlab.modes import clamped_modes
from fiberlab.shapes import fiber_modes, fit_spectrum, modes_table
from fiberlab.spectra import pld_spectrum, random_pld_amplitudes
from fiberlab.synth.images import chord_shape_px

PIXEL_M = 1e-5
LENGTH_PX = 1200.0
N_MODES = 260
SIGMA_PX = 0.05


def pld_population(alpha, slope_rms, n, seed):
    """Clamped-mode amplitudes (px) of n PLD shapes of rms slope ``slope_rms`` over ℓ."""
    q, z = pld_spectrum(LENGTH_PX, 1.0, alpha, 0, N_MODES - 1)
    z *= slope_rms**2 / np.sum(z * q * q)
    return random_pld_amplitudes(z, n, np.random.default_rng(seed))


def bent_points(a_px, rng, sigma_px=SIGMA_PX, angle=0.0):
    """A fiber bent through θ(s) = ζ′(s), ζ = Σ a_k Φ_k(s/ℓ): its exact Z is ζ."""
    u = np.linspace(0.0, LENGTH_PX, int(4 * LENGTH_PX) + 1)
    theta = a_px @ clamped_modes(u / LENGTH_PX, a_px.size, derivative=1) / LENGTH_PX + angle
    mid = 0.5 * (theta[1:] + theta[:-1])
    step = u[1] - u[0]
    # ζ to the left of travel in a y-down image: y = −∫ sin θ
    x = np.r_[0.0, np.cumsum(np.cos(mid) * step)]
    y = np.r_[0.0, np.cumsum(-np.sin(mid) * step)]
    pts = np.column_stack([x, y])[::4]
    return pts + rng.normal(0.0, sigma_px, pts.shape)


def graph_points(a_px, rng, sigma_px=SIGMA_PX):
    """A chord-frame profile ζ0(x) = Σ a_k Φ_k(x/L), single-valued at any slope."""
    x, zeta = chord_shape_px(a_px, LENGTH_PX, step_px=1.0)
    pts = np.column_stack([x, -zeta])
    return pts + rng.normal(0.0, sigma_px, pts.shape)


def alpha_fit(fibers, seed=0):
    return fit_spectrum(modes_table([("f", i, fm) for i, fm in enumerate(fibers)]), n_boot=100,
                        rng=seed)  # fmt: skip


def test_the_frame_of_a_straight_tilted_line_is_flat_with_its_direction():
    t = np.linspace(0.0, 100.0, 201)
    s, z, theta, mean = intrinsic_frame(np.column_stack([t * np.cos(0.3), t * np.sin(0.3)]))
    assert s[-1] == pytest.approx(100.0)
    assert np.abs(z).max() < 1e-12 and np.abs(theta).max() < 1e-12
    assert mean == pytest.approx(0.3)


def test_a_small_slope_fiber_has_the_same_amplitudes_in_both_frames():
    rng = np.random.default_rng(1)
    a = pld_population(3.0, 0.01, 1, seed=1)[0]
    pts = graph_points(a, rng, sigma_px=0.0)
    chord = fiber_modes(pts, np.full(len(pts), 0.05), PIXEL_M, ends="clamped")
    arc = intrinsic_modes(pts, np.full(len(pts), 0.05), PIXEL_M, ends="clamped")
    k = slice(0, 20)
    # differences are of second order in the slope (1e-4 of the amplitude here)
    assert arc.amplitude_m[k] == pytest.approx(chord.amplitude_m[k], abs=2e-3 * np.abs(a).max()
                                               * PIXEL_M)  # fmt: skip
    assert arc.floor_m2 == pytest.approx(chord.floor_m2, rel=0.02)


def test_intrinsic_amplitudes_are_exact_at_any_slope_and_any_orientation():
    rng = np.random.default_rng(2)
    a = pld_population(2.5, 0.6, 1, seed=2)[0]
    ref = None
    for angle in (0.0, 1.1, -2.5):
        fm = intrinsic_modes(bent_points(a, rng, sigma_px=0.0, angle=angle),
                             np.full(1201, 0.05), PIXEL_M, ends="clamped")  # fmt: skip
        got = np.abs(fm.amplitude_m[:30]) / PIXEL_M
        assert got == pytest.approx(np.abs(a[:30]), abs=0.02 * np.abs(a).max())
        ref = got if ref is None else ref
        assert got == pytest.approx(ref, abs=1e-6 * np.abs(a).max())


def test_a_reversed_fiber_has_the_same_intrinsic_power():
    rng = np.random.default_rng(3)
    pts = bent_points(pld_population(3.0, 0.4, 1, seed=3)[0], rng)
    fwd = intrinsic_modes(pts, np.full(len(pts), SIGMA_PX), PIXEL_M, ends="clamped")
    bwd = intrinsic_modes(pts[::-1], np.full(len(pts), SIGMA_PX), PIXEL_M, ends="clamped")
    assert bwd.amplitude_m**2 == pytest.approx(fwd.amplitude_m**2, rel=1e-6, abs=1e-20)


@pytest.mark.parametrize("slope_rms", [0.3, 0.6])
def test_intrinsic_alpha_of_fibers_bent_through_their_tangent_angle(slope_rms):
    rng = np.random.default_rng(10)
    pops = pld_population(3.0, slope_rms, 30, seed=10)
    pts = [bent_points(a, rng) for a in pops]
    folds = 0
    for p in pts:
        try:
            fiber_modes(p, np.full(len(p), SIGMA_PX), PIXEL_M)
        except ValueError as e:
            assert "folds back" in str(e)
            folds += 1
    if slope_rms >= 0.6:
        assert folds > 0  # curls: the chord frame does not exist for some of them
    fit = alpha_fit([intrinsic_modes(p, np.full(len(p), SIGMA_PX), PIXEL_M) for p in pts])
    assert fit.verdict != "withheld", fit.reasons
    assert abs(fit.alpha - 3.0) < 2.0 * fit.alpha_stderr, (fit.alpha, fit.alpha_stderr)


def test_chord_alpha_of_steep_graph_shaped_fibers():
    rng = np.random.default_rng(20)
    pops = pld_population(2.8, 0.45, 30, seed=20)
    fibers = [fiber_modes(p, np.full(len(p), SIGMA_PX), PIXEL_M)
              for p in (graph_points(a, rng) for a in pops)]  # fmt: skip
    assert max(fm.max_slope for fm in fibers) > 1.2
    fit = alpha_fit(fibers)
    assert fit.verdict != "withheld", fit.reasons
    assert abs(fit.alpha - 2.8) < 2.0 * fit.alpha_stderr, (fit.alpha, fit.alpha_stderr)


def test_the_two_alphas_agree_at_small_slopes():
    rng = np.random.default_rng(30)
    pts = [bent_points(a, rng) for a in pld_population(3.0, 0.05, 30, seed=30)]
    sig = np.full(len(pts[0]), SIGMA_PX)
    chord = alpha_fit([fiber_modes(p, sig, PIXEL_M) for p in pts])
    arc = alpha_fit([intrinsic_modes(p, sig, PIXEL_M) for p in pts])
    # the same fibers: the difference is far inside either error
    assert abs(chord.alpha - arc.alpha) < 0.5 * min(chord.alpha_stderr, arc.alpha_stderr)


def test_bending_energy_ratio_falls_with_slope_and_refuses_nonsense():
    r = [bending_energy_ratio([0.0, a, 0.3 * a], 0.01) for a in (1e-7, 1e-5, 1e-4, 5e-4)]
    assert r[0] == pytest.approx(1.0, abs=1e-6)
    assert all(x > y for x, y in zip(r[:-1], r[1:], strict=True))
    assert np.isnan(bending_energy_ratio([0.0, 0.0], 0.01))
    with pytest.raises(ValueError):
        bending_energy_ratio([], 0.01)
    with pytest.raises(ValueError):
        bending_energy_ratio([1e-4], -1.0)


def test_bad_centerlines_are_refused():
    with pytest.raises(ValueError, match="N >= 3"):
        intrinsic_frame([[0, 0], [1, 1]])
    with pytest.raises(ValueError, match="repeated"):
        intrinsic_frame([[0, 0], [1, 1], [1, 1], [2, 2]])
