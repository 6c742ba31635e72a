"""Detection and sub-pixel centerlines, against the exact truth of fiberlab.synth.images."""

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fiberlab import centerline as cl
from fiberlab import shapes
from fiberlab.synth import images as si

FAST = dict(shape=(400, 1300), length_px=1150.0, alpha=3.0)


def _rms_perp(c, truth):
    d = truth.perpendicular_distance(c.points_px[1:-1])
    return float(np.sqrt(np.mean(d**2)))


def _run(s, **kw):
    img = s.image if s.image.ndim == 2 else s.image.mean(axis=2)
    scale = 255.0 if s.image.dtype == np.uint8 else 65535.0
    return cl.extract_centerlines(img / scale, **kw)


@pytest.mark.parametrize(
    "width, blur, profile",
    [(2.0, 1.0, "gaussian"), (2.5, 0.8, "cylinder"), (6.0, 0.7, "cylinder"), (10.0, 0.6, "bar")],
)
def test_rms_error_within_1p3_of_cramer_rao(width, blur, profile):
    # SNR ≈ 15 (contrast 0.3, noisy sensor) with gradient and vignetting: the target regime
    render = dict(blur_px=blur, profile=profile, contrast=0.3, full_well_e=3000.0,
                  read_noise_e=8.0, gradient=0.3, vignetting=0.2)  # fmt: skip
    s = si.synth_image(seed=11, width_px=width, **FAST, **render)
    assert 12 < s.snr < 20
    cls, det = _run(s)
    assert len(cls) == 1
    c, f = cls[0], s.fibers[0]
    bound = si.cramer_rao_px(width, blur, contrast=0.3, full_well_e=3000.0, read_noise_e=8.0,
                             profile=profile, angle_rad=f.angle_rad)  # fmt: skip
    rms = _rms_perp(c, f)
    assert rms < 1.3 * bound, (rms, bound)
    # the reported per-point σ is honest (within 25 % of the actual scatter)
    pred = np.sqrt(np.mean(c.sigma_px[1:-1] ** 2))
    assert 0.8 < rms / pred < 1.25
    # thick fibers: ≤ 0.10 px at SNR ≥ 15 (the example)
    if width >= 4:
        assert rms < 0.10
    assert c.model in ("gaussian", "bar") and c.width_px > 0


def test_ends_are_subpixel():
    errs = []
    for seed in range(3):
        s = si.synth_image(seed=seed, width_px=4.0, **FAST)
        c, f = _run(s)[0][0], s.fibers[0]
        ends = c.points_px[[0, -1]]
        truth = np.array([f.start_px, f.end_px])
        if np.hypot(*(ends[0] - truth[0])) > np.hypot(*(ends[0] - truth[1])):
            truth = truth[::-1]
        errs.append(np.hypot(*(ends - truth).T))
    assert np.max(errs) < 0.3


def test_jpeg_dust_and_illumination():
    s = si.synth_image(seed=4, width_px=5.0, jpeg_quality=85, n_dust=40, n_blobs=3,
                       gradient=0.5, vignetting=0.3, **FAST)  # fmt: skip
    cls, det = _run(s)
    assert len(cls) == 1
    rejected = [c for c in det.candidates if c.status == "rejected"]
    assert len(rejected) >= 3  # blobs are detected and rejected, not measured
    assert _rms_perp(cls[0], s.fibers[0]) < 0.1


def test_light_polarity_and_16bit_colour():
    s = si.synth_image(seed=8, width_px=4.0, polarity="light", bit_depth=16, colour=True,
                       **FAST)  # fmt: skip
    assert _run(s)[0] == []  # wrong polarity: nothing dark to find
    cls, _ = _run(s, polarity="light")
    assert len(cls) == 1 and _rms_perp(cls[0], s.fibers[0]) < 0.1


def test_several_fibers_all_found_and_ordered_points():
    s = si.synth_image(seed=21, shape=(900, 1300), n_fibers=4, length_px=(700, 1000),
                       width_px=3.0, max_tilt_rad=0.5, n_dust=20)  # fmt: skip
    cls, det = _run(s)
    assert len(cls) == 4
    for c in cls:
        # each centerline belongs to exactly one truth fiber, with sub-0.1 px error
        errs = [_rms_perp(c, f) for f in s.fibers]
        assert sorted(errs)[0] < 0.1 and sorted(errs)[1] > 5
        steps = np.hypot(*np.diff(c.points_px, axis=0).T)
        assert np.all(steps > 0.3) and np.all(steps < 3.0)  # ordered along the fiber


def test_border_touching_fiber_is_excluded_with_reason():
    s = si.synth_image(seed=2, width_px=4.0, touch_border=True, **FAST)
    cls, det = _run(s)
    assert cls == []
    assert len(det.excluded) == 1 and "border" in det.excluded[0].reason


def _straight(start, angle, length, width):
    return si.make_fiber(np.zeros(5), length, start_px=start, angle_rad=angle, width_px=width,
                         pixel_size_m=1e-6)  # fmt: skip


def test_crossing_and_touching_fibers_are_excluded():
    a = _straight((100.0, 300.0), 0.05, 1000.0, 4.0)
    b = _straight((400.0, 80.0), 0.9, 500.0, 4.0)  # crosses a
    s = si.render_fiber_image((600, 1300), [a, b], rng=1)
    cls, det = _run(s)
    assert cls == []
    assert any("branched" in c.reason for c in det.excluded)


def test_hook_and_loop_are_excluded():
    img = np.full((500, 1200), 200, np.uint8)
    t = np.linspace(0, 1, 800)
    # a J: straight run, then a tight turn back (not single-valued along the chord)
    hook = np.r_[np.column_stack([100 + 800 * t, 150 + 0 * t]),
                 np.column_stack([900 + 60 * np.sin(np.pi * t), 210 - 60 * np.cos(np.pi * t)]),
                 np.column_stack([900 - 300 * t, 270 + 0 * t])]  # fmt: skip
    cv2.polylines(img, [np.round(hook).astype(np.int32).reshape(-1, 1, 2)], False, 80, 4)
    # a loop (self-crossing): a line with a full turn in it
    ang = np.linspace(0, 2 * np.pi, 400)
    loop = np.r_[np.column_stack([100 + 400 * t, 420 + 0 * t]),
                 np.column_stack([500 + 40 * np.sin(ang), 380 + 40 * np.cos(ang)]),
                 np.column_stack([500 + 500 * t, 420 + 0 * t])]  # fmt: skip
    cv2.polylines(img, [np.round(loop).astype(np.int32).reshape(-1, 1, 2)], False, 80, 4)
    img = cv2.GaussianBlur(img, (0, 0), 1.0).astype(float) / 255
    img += np.random.default_rng(0).normal(0, 0.01, img.shape)
    cls, det = cl.extract_centerlines(img)
    assert cls == []
    reasons = " | ".join(c.reason for c in det.excluded)
    assert len(det.excluded) == 2, reasons
    assert "single-valued" in reasons
    assert "loop" in reasons or "branched" in reasons


def test_no_fiber_only_specks():
    s = si.render_fiber_image((600, 800), [], n_dust=10, n_blobs=3, rng=3)
    det = cl.detect_fibers(s.image / 255.0)
    assert det.fibers == [] and det.excluded == []
    assert all(c.status == "rejected" for c in det.candidates)


def test_knobs_trade_precision_for_points():
    s = si.synth_image(seed=12, width_px=4.0, contrast=0.3, full_well_e=3000.0, **FAST)
    c1 = _run(s, spacing_px=1.0)[0][0]
    c2 = _run(s, spacing_px=2.0)[0][0]
    assert len(c2.points_px) == pytest.approx(len(c1.points_px) / 2, rel=0.05)
    # twice the pixels per point: about √2 smaller error per point
    ratio = _rms_perp(c1, s.fibers[0]) / _rms_perp(c2, s.fibers[0])
    assert 1.15 < ratio < 1.75
    with pytest.raises(ValueError):
        cl.refine_centerline(np.zeros((50, 50)), np.zeros((3, 2)))


_AMPS = np.zeros(20)
_AMPS[[0, 2, 5, 11]] = [5.0, -3.0, 1.0, 0.4]


def _measure_rotated(angle, dx, dy, seed):
    f = si.make_fiber(_AMPS, 500.0, start_px=(300 - 250 * np.cos(angle) + dx,
                      300 - 250 * np.sin(angle) + dy), angle_rad=angle, width_px=4.0,
                      pixel_size_m=1e-6)  # fmt: skip
    s = si.render_fiber_image((600, 600), [f], rng=seed)
    cls, _ = _run(s)
    assert len(cls) == 1
    return f, cls[0], shapes.fiber_modes(cls[0].points_px, cls[0].sigma_px, 1e-6)


_REFERENCE = {}


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    angle=st.floats(-np.pi, np.pi),
    dx=st.floats(0, 1),
    dy=st.floats(0, 1),
)
def test_error_and_amplitudes_invariant_to_rotation_and_translation(angle, dx, dy):
    f, c, fm = _measure_rotated(angle, dx, dy, seed=int(1000 * dx) + 1)
    bound = si.cramer_rao_px(4.0, 0.7, angle_rad=angle)
    assert _rms_perp(c, f) < 1.3 * bound
    # the same shape measured at angle 0 (another noise realisation): amplitudes agree within
    # the noise of the two (the canonical orientation flips them for |angle| > π/2)
    if "ref" not in _REFERENCE:
        _REFERENCE["ref"] = _measure_rotated(0.0, 0.0, 0.0, seed=12345)[2]
    ref = _REFERENCE["ref"]
    cs, sn = np.cos(angle), np.sin(angle)
    flip = cs < -1e-12 or (abs(cs) <= 1e-12 and sn < 0)
    a = shapes.reverse_amplitudes(fm.amplitude_m[:20]) if flip else fm.amplitude_m[:20]
    noise = np.sqrt(fm.floor_m2[:20] + ref.floor_m2[:20])
    assert np.all(np.abs(a - ref.amplitude_m[:20]) < 5 * noise)


def test_qc_overlay_marks_centerline_and_exclusions():
    a = si.make_fiber(np.zeros(5), 800.0, start_px=(100.0, 200.0), angle_rad=0.0, width_px=4.0,
                      pixel_size_m=1e-6)  # fmt: skip
    b = si.make_fiber(np.zeros(5), 300.0, start_px=(-50.0, 400.0), angle_rad=0.0, width_px=4.0,
                      pixel_size_m=1e-6)  # fmt: skip
    s = si.render_fiber_image((500, 1000), [a, b], n_dust=5, rng=2)
    cls, det = _run(s)
    assert len(cls) == 1 and len(det.excluded) == 1
    out = cl.qc_overlay(s.image / 255.0, cls, det)
    assert out.shape == (500, 1000, 3) and out.dtype == np.uint8
    g = out[200, 500]
    assert g[1] > 150 and g[0] < 100 and g[2] < 100  # green on the measured fiber
    r = out[400, 100]
    assert r[2] > 150 and r[1] < 100  # red on the border-touching one
    small = cl.qc_overlay(s.image / 255.0, cls, det, max_side_px=500)
    assert max(small.shape[:2]) == 500
