"""The synthetic photo generator: determinism, truth consistency, options."""

import cv2
import numpy as np
import pytest

from fiberlab.modes import clamped_modes, project
from fiberlab.shapes import chord_frame
from fiberlab.synth import images as si

SMALL = dict(shape=(300, 700), length_px=600.0, width_px=4.0, alpha=3.0)


def test_deterministic_by_seed():
    a = si.synth_image(seed=5, n_dust=3, **SMALL)
    b = si.synth_image(seed=5, n_dust=3, **SMALL)
    c = si.synth_image(seed=6, n_dust=3, **SMALL)
    assert np.array_equal(a.image, b.image)
    assert np.array_equal(a.fibers[0].amplitudes_m, b.fibers[0].amplitudes_m)
    assert not np.array_equal(a.image, c.image)


def test_truth_amplitudes_reproduce_truth_points():
    s = si.synth_image(seed=1, **SMALL)
    f = s.fibers[0]
    x, z, L, _, rev = chord_frame(f.points_px, s.pixel_size_m, canonical=False)
    assert L == pytest.approx(f.length_m, rel=1e-9)
    a = project(x, z, 40, spline_degree=5)
    np.testing.assert_allclose(a, f.amplitudes_m[:40], atol=1e-6 * np.abs(f.amplitudes_m).max())


def test_rendered_intensity_centroid_follows_truth():
    # Independent of any fit model: on a noise-free, near-horizontal fiber the absorbance
    # centroid of each column lies on the true centerline.
    amps = np.zeros(30)
    amps[[0, 3, 7]] = [6.0, -2.0, 1.0]
    f = si.make_fiber(amps, 600.0, start_px=(50.0, 150.3), angle_rad=0.0, width_px=5.0,
                      pixel_size_m=1e-6)  # fmt: skip
    s = si.render_fiber_image((300, 700), [f], full_well_e=1e12, read_noise_e=0.0,
                              bit_depth=16, gradient=0.0, vignetting=0.0, rng=0)  # fmt: skip
    img = s.image.astype(float) / 65535
    cols = np.arange(100, 600)
    rows = np.arange(img.shape[0])[:, None]
    depth = np.clip(s.background - img[:, cols], 0, None)
    centroid = (depth * rows).sum(0) / depth.sum(0)
    truth = 150.3 - amps @ clamped_modes((cols - 50.0) / 600.0, 30)  # ζ is to the left: −y
    assert np.sqrt(np.mean((centroid - truth) ** 2)) < 0.02


def test_cross_profile_shape():
    d = np.linspace(-10, 10, 2001)
    for prof in ("cylinder", "bar", "gaussian"):
        p = si.cross_profile(d, 6.0, 0.7, profile=prof)
        assert p.max() == pytest.approx(1.0, abs=1e-3)
        np.testing.assert_allclose(p, p[::-1], atol=1e-12)
        half = d[p >= 0.5]
        assert 4.0 < half[-1] - half[0] < 7.5  # FWHM near the diameter
    with pytest.raises(ValueError):
        si.cross_profile(d, 6.0, 0.7, profile="square")


def test_options_bit_depth_colour_jpeg_border(tmp_path):
    s16 = si.synth_image(seed=2, bit_depth=16, **SMALL)
    assert s16.image.dtype == np.uint16 and s16.image.max() > 255
    col = si.synth_image(seed=2, colour=True, **SMALL)
    assert col.image.shape == (300, 700, 3)
    jp = si.synth_image(seed=2, jpeg_quality=80, **SMALL)
    assert jp.encoded[:2] == b"\xff\xd8"
    back = cv2.imread(str(jp.save(tmp_path / "a.jpg")), cv2.IMREAD_UNCHANGED)
    assert np.array_equal(back, jp.image)
    edge = si.synth_image(seed=2, touch_border=True, **SMALL)
    assert edge.fibers[0].touches_border
    assert not si.synth_image(seed=2, **SMALL).fibers[0].touches_border


def test_several_fibers_do_not_overlap():
    s = si.synth_image(seed=3, shape=(700, 900), n_fibers=4, length_px=(500, 700),
                       max_tilt_rad=0.4, n_dust=10, n_blobs=2)  # fmt: skip
    assert len(s.fibers) == 4
    for i, f in enumerate(s.fibers):
        for g in s.fibers[i + 1 :]:
            d = np.abs(g.perpendicular_distance(f.points_px[::20]))
            assert d.min() > 2 * f.width_px


def test_default_amplitude_gives_requested_slope():
    rng_slopes = []
    for seed in range(6):
        s = si.synth_image(seed=seed, alpha=2.0, slope_rms=0.05, shape=(200, 900),
                           length_px=800.0, angle_rad=0.0)  # fmt: skip
        f = s.fibers[0]
        rng_slopes.append(np.sqrt(np.mean(np.gradient(f.zeta_px, f.x_px) ** 2)))
    assert 0.03 < np.mean(rng_slopes) < 0.07


def test_cramer_rao_scaling():
    b1 = si.cramer_rao_px(4.0, 0.7, full_well_e=2e4)
    b4 = si.cramer_rao_px(4.0, 0.7, full_well_e=8e4, read_noise_e=20.0)
    assert b4 == pytest.approx(b1 / 2, rel=0.05)  # 4× photons → half the error
    # thin Gaussian-like fiber: about 1.5/SNR or better
    snr = 0.5 * 0.75 / (np.sqrt(0.75 * 2e4 + 100) / 2e4)
    assert 0.5 / snr < si.cramer_rao_px(2.0, 1.0) < 1.6 / snr


def test_free_snippets_have_chord_ends_and_end_slopes_of_their_own():
    # ends="free": the middle third of a fiber three times as long, in its own chord frame:
    # ζ = 0 at both ends (the chord) but end slopes of the size of its slopes, unlike Σ a_k Φ_k
    rng = np.random.default_rng(2)
    slopes = []
    for _ in range(20):
        parent = si.pld_amplitudes_px(1800.0, 3.0, 20.0, 120, rng)
        x, zeta = si.snippet_shape_px(parent, 1800.0)
        assert zeta[0] == 0.0 and zeta[-1] == 0.0
        assert x[0] == 0.0 and 595.0 < x[-1] < 620.0  # the chord of a third of the parent
        assert np.allclose(np.diff(x), np.diff(x)[0]) and np.diff(x)[0] <= 0.5
        rms = np.sqrt(np.mean(np.gradient(zeta, x) ** 2))
        slopes.append(abs((zeta[2] - zeta[0]) / (x[2] - x[0])) / rms)
    assert np.median(slopes) > 0.3  # a clamped shape's is 0
    img = si.synth_image(seed=4, ends="free", **SMALL)
    assert img.fibers[0].amplitudes_m.size > 0 and 595.0 < img.fibers[0].length_m / 5e-6 < 620.0
    with pytest.raises(ValueError, match="ends"):
        si.synth_image(seed=4, ends="loose", **SMALL)
    with pytest.raises(ValueError, match="clamped"):
        si.synth_image(seed=4, ends="free", amplitudes_px=np.ones(3), **SMALL)
