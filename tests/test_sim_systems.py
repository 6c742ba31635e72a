"""Intrinsic shapes of the simulated stacks."""

import numpy as np
import pytest

from fiberlab.errors import InputError
from fiberlab.modes import clamped_modes
from fiberlab.sim.systems import make_stack, pld_stack, realised_spectrum, ref_stack, smd_stack


def test_ref_alternates_phase_and_has_peak_to_trough_d0():
    st = ref_stack(4, 200, n_waves=4, d0=2.0, kappa=1500.0)
    assert st.Lx == 200 and st.wavelength == 50
    assert np.allclose(st.zeta0[0], -st.zeta0[1]) and np.allclose(st.zeta0[0], st.zeta0[2])
    assert np.ptp(st.zeta0[0]) == pytest.approx(2.0)
    assert st.kappa == 1500.0


def test_smd_phases_are_random_and_seeded():
    a = smd_stack(6, 160, n_waves=4, amplitude=1.0, seed=3)
    b = smd_stack(6, 160, n_waves=4, amplitude=1.0, seed=3)
    c = smd_stack(6, 160, n_waves=4, amplitude=1.0, seed=4)
    assert np.array_equal(a.zeta0, b.zeta0) and not np.allclose(a.zeta0, c.zeta0)
    assert np.allclose(np.max(np.abs(a.zeta0), axis=1), 1.0, atol=4e-3)  # 40 beads per wave


def test_smd_wavelength_spread_keeps_whole_waves():
    st = smd_stack(30, 400, n_waves=8, amplitude=1.0, seed=0, wavelength_spread=0.1)
    # every fiber closes on itself: the value after the last bead equals the first
    spec = np.abs(np.fft.rfft(st.zeta0, axis=1))
    m = np.argmax(spec, axis=1)
    assert len(set(m)) > 1 and np.all(spec[np.arange(30), m] > 0.49 * 400)


def test_pld_shapes_are_clamped_mode_sums_and_periodic():
    st = pld_stack(5, 300, alpha=3.0, zeta_rms=1.0, kmin=1, kmax=20, seed=1)
    assert np.allclose(st.zeta0[:, 0], 0.0, atol=1e-12)  # Φ_k(0) = 0: closes at the seam
    # slope continuity across the seam (C¹-periodic): both one-sided slopes tend to 0
    dz_end = st.zeta0[:, -1] - st.zeta0[:, -2]
    dz_start = st.zeta0[:, 1] - st.zeta0[:, 0]
    assert np.abs(dz_end).max() < 0.02 and np.abs(dz_start).max() < 0.02
    u = np.arange(300) / 300
    basis = clamped_modes(u, 21)
    a = np.linalg.lstsq(basis.T, st.zeta0.T, rcond=None)[0]
    assert np.abs(a[0]).max() < 1e-10  # k < kmin removed


def test_realised_spectrum_recovers_drawn_amplitudes():
    st = pld_stack(40, 400, alpha=3.5, zeta_rms=1.0, kmin=1, kmax=15, seed=2)
    q, z, a = realised_spectrum(st)
    assert z.size == 16 and z[0] < 1e-10
    # ⟨a_k²⟩ over 40 fibers scatters by √(2/40) ≈ 22 % around the design spectrum
    ratio = z[1:] / st.design_z
    assert np.all(np.abs(np.log(ratio)) < np.log(2.2)) and abs(np.mean(ratio) - 1) < 0.25
    assert q[1:] == pytest.approx(st.design_q, rel=1e-12)


def test_bad_arguments_are_value_errors():
    with pytest.raises(ValueError, match="slope"):
        pld_stack(2, 100, alpha=2.0, zeta_rms=5.0, kmin=1, kmax=20)
    with pytest.raises(ValueError, match="beads per"):
        ref_stack(2, 40, n_waves=10, d0=1.0)
    with pytest.raises(ValueError, match="d0 must be positive"):
        ref_stack(2, 100, n_waves=2, d0=-1.0)
    with pytest.raises(ValueError, match="n_fibers must be an integer"):
        ref_stack(2.0, 100, n_waves=2, d0=1.0)
    with pytest.raises(ValueError, match="alpha"):
        pld_stack(2, 100, alpha=0.5, zeta_rms=1.0, kmax=10)
    with pytest.raises(ValueError, match="wavelength_spread"):
        smd_stack(2, 100, n_waves=2, amplitude=1.0, wavelength_spread=-0.1)
    assert not issubclass(InputError, ValueError)  # the builders' errors are not file errors


def test_make_stack_reports_settings_as_input_errors():
    # the sweep file and the paper settings go through make_stack: same messages, InputError
    with pytest.raises(InputError, match="unknown system"):
        make_stack("wavy", n_fibers=2)
    with pytest.raises(InputError, match="pld system"):
        make_stack("pld", n_fibers=2, n_beads=100, alpha=2.0, zeta_rms=1.0, colour="red")
    with pytest.raises(InputError, match="slope"):
        make_stack("pld", n_fibers=2, n_beads=100, alpha=2.0, zeta_rms=5.0, kmin=1, kmax=20)


@pytest.mark.parametrize("n_fibers", [16, 32])
def test_smd_neighbours_never_share_a_wavelength_and_first_touch_near_2a(n_fibers):
    """Two neighbours with one λ touch at 2A|sin(Δφ/2)| < 2A; with distinct λ a pair's phase
    runs through every value, and the stack first touches where the integral does, at 2A."""
    from fiberlab.sim.forces import CONTACT_DIAMETER
    from fiberlab.sim.protocol import contact_positions

    for seed in range(8):
        st = smd_stack(n_fibers, 500, n_waves=10, amplitude=1.0, seed=seed,
                       wavelength_spread=0.1)  # fmt: skip
        z = st.zeta0
        waves = np.rint(np.abs(np.fft.rfft(z, axis=1)).argmax(axis=1))
        assert np.all(np.diff(waves) != 0), seed
        _, gap = contact_positions(st)
        assert (gap - n_fibers * CONTACT_DIAMETER) / n_fibers >= 1.97, seed


def test_smd_with_a_spread_too_narrow_to_differ_still_steps_off():
    st = smd_stack(4, 400, n_waves=10, amplitude=1.0, seed=0, wavelength_spread=1e-4)
    waves = np.abs(np.fft.rfft(st.zeta0, axis=1)).argmax(axis=1)
    assert np.all(np.diff(waves) != 0)


def test_pld_exact_spectrum_realises_the_design_spectrum_on_few_fibers():
    """exact_spectrum rescales each mode over the stack: the realised spectrum equals the
    design's to rounding, the draw's signs are kept, and plain runs keep their identity."""
    from fiberlab.sim.systems import realised_spectrum

    plain = pld_stack(6, 256, alpha=3.0, zeta_rms=1.0, kmax=12, seed=4)
    exact = pld_stack(6, 256, alpha=3.0, zeta_rms=1.0, kmax=12, seed=4, exact_spectrum=True)
    _, z_plain, a_plain = realised_spectrum(plain)
    _, z_exact, a_exact = realised_spectrum(exact)
    np.testing.assert_allclose(z_exact[1:], exact.design_z, rtol=1e-6)
    assert np.max(np.abs(z_plain[1:] / plain.design_z - 1)) > 0.2  # 6 fibers scatter
    # each mode is the same draw times one positive factor
    factor = a_exact[:, 1:] / a_plain[:, 1:]
    np.testing.assert_allclose(factor, np.broadcast_to(factor[0], factor.shape), rtol=1e-6)
    assert np.all(factor > 0)
    assert "exact_spectrum" not in plain.params and exact.params["exact_spectrum"] is True
