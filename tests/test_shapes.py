"""Chord frame, amplitudes, noise floor, end-slope leakage, and α recovery from photos."""

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fiberlab import centerline as cl
from fiberlab import shapes
from fiberlab.errors import InputError
from fiberlab.modes import clamped_modes, clamped_roots, project
from fiberlab.spectra import pld_spectrum, random_pld_amplitudes
from fiberlab.synth import images as si

PIX = 5e-6


def _points(x, zeta, angle=0.3, origin=(10.0, 20.0)):
    e = np.array([np.cos(angle), np.sin(angle)])
    n = np.array([e[1], -e[0]])
    return np.asarray(origin) + np.outer(x, e) + np.outer(zeta, n)


def test_chord_frame_recovers_shape_and_canonical_orientation():
    x = np.linspace(0, 1000, 1001)
    zeta = 5 * np.sin(np.pi * x / 1000) ** 2
    for angle in (0.3, 2.5, -1.2, np.pi / 2):
        xm, zm, L, ang, rev = shapes.chord_frame(_points(x, zeta, angle), PIX)
        assert L == pytest.approx(1000 * PIX)
        assert np.cos(ang) > 0 or (np.cos(ang) == pytest.approx(0) and np.sin(ang) > 0)
        expect = zeta if not rev else -zeta[::-1]
        np.testing.assert_allclose(zm, expect * PIX, atol=1e-9 * PIX * 1000)
        assert rev == (np.cos(angle) < -1e-12)


@settings(max_examples=25, deadline=None)
@given(angle=st.floats(-np.pi, np.pi), ox=st.floats(-1e3, 1e3), oy=st.floats(-1e3, 1e3))
def test_amplitudes_invariant_to_rotation_translation_and_order(angle, ox, oy):
    rng = np.random.default_rng(0)
    a_true = rng.normal(0, 1, 30) / (np.arange(30) + 1.5) ** 1.5 * 10
    x = np.linspace(0, 800, 801)
    zeta = a_true @ clamped_modes(x / 800, 30)
    pts = _points(x, zeta, angle, (ox, oy))
    fm = shapes.fiber_modes(pts, np.full(len(x), 0.05), PIX, n_modes=30)
    a = shapes.reverse_amplitudes(fm.amplitude_m) if fm.reversed else fm.amplitude_m
    np.testing.assert_allclose(a, a_true * PIX, atol=1e-6 * PIX)
    fm2 = shapes.fiber_modes(pts[::-1], np.full(len(x), 0.05), PIX, n_modes=30)
    np.testing.assert_allclose(fm2.amplitude_m, fm.amplitude_m, atol=1e-12)


def test_project_uniform_matches_modes_project():
    rng = np.random.default_rng(3)
    a = rng.normal(0, 1, 150) / (np.arange(150) + 1.5)
    x = np.sort(np.r_[0, rng.uniform(0, 2000, 2400), 2000])  # uneven, ~1 px spacing
    zeta = a @ clamped_modes(x / 2000, 150)
    fast = shapes.project_uniform(x, zeta, 150)
    ref = project(x, zeta, 150, spline_degree=5)
    assert np.max(np.abs(fast - ref)) < 1e-3 * np.max(np.abs(a)) / 150 * 10
    np.testing.assert_allclose(fast, a, atol=2e-3 * np.abs(a).max())


def test_end_slope_leakage_is_exact_and_falls_as_inverse_beta_squared():
    L, th0, th1 = 1.0, 0.02, -0.01
    x = np.linspace(0, L, 4001)
    # ζ(0)=ζ(L)=0, ζ'(0)=th0, ζ'(L)=th1, and ζ'''' = 0: a cubic
    zeta = th0 * x - (2 * th0 + th1) * x**2 / L + (th0 + th1) * x**3 / L**2
    a = project(x, zeta, 60, spline_degree=5)
    leak = shapes.end_slope_leakage(L, th0, th1, 60)
    np.testing.assert_allclose(a, leak, atol=1e-7 * np.abs(leak).max())
    beta = clamped_roots(60)
    scaled = np.abs(leak * beta**2)[10:]
    # |a_k| β² → 2L|θ0 ∓ θ1|: two interleaved constants (even/odd k), no decay left
    for parity in (0, 1):
        v = scaled[parity::2]
        assert v.std() / v.mean() < 0.02
    assert scaled[0::2].mean() / scaled[1::2].mean() == pytest.approx(
        abs(th0 + th1) / abs(th0 - th1), rel=0.05
    ) or scaled[1::2].mean() / scaled[0::2].mean() == pytest.approx(
        abs(th0 + th1) / abs(th0 - th1), rel=0.05
    )


def test_noise_floor_matches_white_noise_plateau():
    rng = np.random.default_rng(5)
    x = np.arange(0, 2001.0)
    sig = np.full(x.size, 0.08)
    ratios = []
    a2 = []
    for _ in range(8):
        zeta = rng.normal(0, 0.08, x.size)  # the ends too: their error tilts the chord
        fm = shapes.fiber_modes(_points(x, zeta), sig, PIX)
        ratios.append(fm.plateau_ratio)
        a2.append(fm.amplitude_m[:200] ** 2 / fm.floor_m2[:200])
    assert np.mean(ratios) == pytest.approx(1.0, abs=0.1)
    assert np.mean(a2) == pytest.approx(1.0, abs=0.1)
    assert not fm.resolved[5:].any()  # pure noise resolves (almost) nothing


def _table_from_shapes(alpha, n_fib, slope, rng, sigma=0.05, L=2000.0, ends="clamped"):
    """Modes table of synthetic point sets: PLD shape + optional end slopes + point noise."""
    x = np.arange(0, L + 1)
    q, z = pld_spectrum(L, 1.0, alpha, 0, 299)
    zr = 0.05 / np.sqrt(np.sum(z * q * q))
    _, z = pld_spectrum(L, zr, alpha, 0, 299)
    basis = clamped_modes(x / L, 300)
    rows = []
    for i in range(n_fib):
        a = random_pld_amplitudes(z, 1, rng)[0]
        th0, th1 = rng.normal(0, slope, 2)
        zeta = a @ basis + th0 * x - (2 * th0 + th1) * x**2 / L + (th0 + th1) * x**3 / L**2
        zeta = zeta + rng.normal(0, sigma, x.size)
        fm = shapes.fiber_modes(
            _points(x, zeta), np.full(x.size, sigma), PIX, n_modes=300, ends=ends
        )
        rows.append(("synthetic", i, fm))
    return shapes.modes_table(rows)


def test_leakage_keeps_the_fit_range_where_the_signal_dominates():
    # α = 5 shapes with real end slopes (rms 0.015): their q⁻⁴ leakage overtakes the q⁻⁵ signal
    rng = np.random.default_rng(7)
    table = _table_from_shapes(5.0, 30, 0.015, rng)
    with_leak = shapes.fit_spectrum(table, n_boot=50, rng=1)
    no_leak = shapes.fit_spectrum(table, leakage="ignore", n_boot=50, rng=1)
    # without the leakage term the range runs deep into the leakage and α is biased low
    assert no_leak.q_max_per_m > 2 * with_leak.q_max_per_m
    assert no_leak.alpha < 5.0 - 3 * no_leak.alpha_stderr
    assert abs(with_leak.alpha - 5.0) < 2 * with_leak.alpha_stderr
    assert with_leak.n_points >= 5
    # without end slopes the leakage rule costs (almost) nothing
    clean = _table_from_shapes(5.0, 30, 0.0, np.random.default_rng(7))
    fit = shapes.fit_spectrum(clean, n_boot=50, rng=1)
    assert abs(fit.alpha - 5.0) < max(0.1, 2 * fit.alpha_stderr) and fit.n_points > 30
    with pytest.raises(ValueError):
        shapes.fit_spectrum(clean, leakage="subtract")


def test_modes_table_columns_and_resolved():
    rng = np.random.default_rng(8)
    table = _table_from_shapes(3.0, 3, 0.0, rng)
    for col in ("image", "fiber", "k", "q_per_m", "amplitude_m", "resolved", "floor_m2"):
        assert col in table.columns
    assert table["resolved"].dtype == bool
    per = table.groupby("fiber")["resolved"]
    assert (per.sum() > 20).all() and (per.sum() < per.count()).all()
    with pytest.raises(ValueError):
        shapes.modes_table([])


def _measure_sample(alpha, n_images, seed, per_image=4, **kw):
    """Photos with ``per_image`` fibers each → (image, fiber, FiberModes, truth) rows."""
    rows = []
    for i in range(n_images):
        s = si.synth_image(seed=seed + i, shape=(260 * per_image, 1750), length_px=1650.0,
                           alpha=alpha, n_fibers=per_image, max_tilt_rad=0.03,
                           angle_rad=np.random.default_rng(seed + i).uniform(-0.05, 0.05),
                           width_px=4.0, **kw)  # fmt: skip
        cls, det = cl.extract_centerlines(s.image / 255.0)
        assert len(cls) == per_image
        for j, c in enumerate(cls):
            # match each centerline to its truth fiber
            truth = min(
                s.fibers, key=lambda f: np.abs(f.perpendicular_distance(c.points_px[::50])).mean()
            )
            fm = shapes.fiber_modes(c.points_px, c.sigma_px, s.pixel_size_m)
            rows.append((f"img{i}", j, fm, truth))
    return rows


@pytest.mark.parametrize("alpha", [2.0, 5.0])
def test_alpha_recovered_from_20_photos(alpha):
    rows = _measure_sample(alpha, 5, seed=100 + int(10 * alpha))
    assert len(rows) == 20
    table = shapes.modes_table([r[:3] for r in rows])
    fit = shapes.fit_spectrum(table, n_boot=100, rng=0)
    # the fit's own statistical spread: the same fit on the exact amplitudes
    truth = shapes.modes_table([(name, j, _truth_modes(fm, f)) for name, j, fm, f in rows])
    ref = shapes.fit_spectrum(truth, q_range=(fit.q_min_per_m, fit.q_max_per_m), n_boot=0)
    assert abs(fit.alpha - alpha) < max(0.1, 2 * fit.alpha_stderr), (fit.alpha, fit.alpha_stderr)
    # and the measurement adds no bias beyond what the finite sample itself has
    assert abs(fit.alpha - ref.alpha) < 0.1
    assert fit.n_points >= 5


def _truth_canonical(f):
    """Truth amplitudes in the canonical orientation of shapes.chord_frame."""
    c, s_ = np.cos(f.angle_rad), np.sin(f.angle_rad)
    flip = c < -1e-12 or (abs(c) <= 1e-12 and s_ < 0)
    return shapes.reverse_amplitudes(f.amplitudes_m) if flip else f.amplitudes_m


def _truth_modes(fm, f):
    """The same FiberModes with the exact amplitudes (and no floor) in place of the measured."""
    a = _truth_canonical(f)
    n = min(a.size, fm.k.size)
    fields = {
        key: (val[:n] if isinstance(val, np.ndarray) and val.shape == fm.k.shape else val)
        for key, val in fm.__dict__.items()
    }
    fields.update(amplitude_m=a[:n], floor_m2=np.zeros(n), leakage_m2=np.zeros(n))
    return shapes.FiberModes(**fields)


def test_single_fiber_amplitudes_and_transfer():
    s = si.synth_image(seed=3, shape=(400, 2100), length_px=2000.0, alpha=3.0, angle_rad=0.05,
                       width_px=4.0, zeta_rms_px=20.0)  # fmt: skip
    c = cl.extract_centerlines(s.image / 255.0)[0][0]
    fm = shapes.fiber_modes(c.points_px, c.sigma_px, s.pixel_size_m)
    a_true = _truth_canonical(s.fibers[0])
    n = 300
    a = fm.amplitude_m[:n]
    err = a - a_true
    sd = np.sqrt(fm.floor_m2[:n])
    # modes whose truth is ≥ 60 × the noise (so that 5 % is a 3σ bound): within 5 %
    strong = (np.abs(a_true) > 60 * sd) & fm.in_band[:n]
    assert strong.sum() > 10
    assert np.all(np.abs(err[strong]) < 0.05 * np.abs(a_true[strong]))
    # all resolved modes: errors consistent with the reported floor (no hidden bias)
    res = fm.resolved[:n]
    assert np.sqrt(np.mean((err[res] / sd[res]) ** 2)) < 2.0
    # the top modes hold noise plus some signal (the truth has 300 modes): never below the floor
    assert fm.plateau_ratio > 0.8
    f = s.fibers[0]
    true_max = np.max(np.abs(np.gradient(f.zeta_px, f.x_px)))
    assert 0.5 * true_max < fm.max_slope < 1.1 * true_max


def test_measure_image_errors_name_the_file(tmp_path):
    blank = si.render_fiber_image((200, 300), [], n_dust=5, rng=0)
    p = blank.save(tmp_path / "blank.png")
    with pytest.raises(InputError, match="no fiber found") as exc:
        shapes.measure_image(p, PIX)
    assert "blank.png" in str(exc.value)
    edge = si.synth_image(seed=2, shape=(300, 900), length_px=800.0, touch_border=True)
    p = edge.save(tmp_path / "edge.png")
    with pytest.raises(InputError, match="border"):
        shapes.measure_image(p, PIX)
    ok = si.synth_image(seed=2, shape=(300, 900), length_px=800.0, angle_rad=0.1)
    modes, cls, det = shapes.measure_image(ok.save(tmp_path / "ok.png"), PIX)
    assert len(modes) == 1 and modes[0].length_m == pytest.approx(800 * PIX, rel=2e-3)
    assert isinstance(shapes.modes_table([("ok", 0, modes[0])]), pd.DataFrame)


def _spectrum_with_floor(n_bins=60, n_fibers=32, floor_m2=1e-14):
    """A q⁻³ bin-mean spectrum over two decades measured above a flat noise floor (its bin
    means include the floor), and the bin where it falls below 10 × the floor."""
    q = np.geomspace(300.0, 3e4, n_bins)
    z = 1e-2 * q**-3.0 + floor_m2
    spec = pd.DataFrame({"q_per_m": q, "z_m2": z, "n_fibers": n_fibers})
    floor = np.full(n_bins, floor_m2)
    return spec, floor, int(np.flatnonzero(z <= 10 * floor_m2)[0])


def test_one_low_bin_does_not_cut_the_fit_range():
    # a bin mean of 32 fibers scatters by 25 %: one bin far below its neighbours by chance
    # cut the clean run there when the rule judged each bin alone (issue 29 item 7)
    spec, floor, cross = _spectrum_with_floor()
    dip = spec.copy()
    dip.loc[cross // 2, "z_m2"] = 5 * floor[0]  # below 10 × floor, its neighbours far above
    q = spec["q_per_m"].to_numpy()
    lo, hi = shapes.auto_range(dip, floor, np.zeros(len(q)))
    assert lo == q[0]
    assert q[cross - 3] <= hi <= q[cross]
    # the rule still stops where the spectrum itself reaches the floor
    assert shapes.auto_range(spec, floor, np.zeros(len(q))) == (lo, hi)


def test_a_run_of_low_bins_still_cuts_the_fit_range():
    # smoothing over RANGE_SMOOTHING_BINS bins averages scatter, not a real gap in the signal
    spec, floor, cross = _spectrum_with_floor()
    gap = spec.copy()
    at = cross // 2
    gap.loc[at - 2 : at + 2, "z_m2"] = 2 * floor[0]
    q = spec["q_per_m"].to_numpy()
    lo, hi = shapes.auto_range(gap, floor, np.zeros(len(q)))
    assert (lo, hi) != (q[0], shapes.auto_range(spec, floor, np.zeros(len(q)))[1])
    assert hi < q[at] or lo > q[at]
