"""Detection and sub-pixel centerlines, against the exact truth of fiberlab.synth.images."""

import cv2
import numpy as np
import pytest
from helpers import REALDATA, needs_realdata
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from fiberlab import centerline as cl
from fiberlab import shapes
from fiberlab.errors import InputError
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


def test_a_hook_is_traced_and_a_loop_excluded():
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
    reasons = " | ".join(c.reason for c in det.excluded)
    assert len(det.excluded) == 1, reasons
    assert "loop" in reasons or "branched" in reasons
    # the hook is an open curve: traced end to end, on the drawn line (its tangent angle is
    # measured; only its chord-frame profile does not exist)
    (hooked,) = cls
    ends = hooked.points_px[[0, -1]]
    assert sorted(np.round(ends[:, 0], -1)) == [100.0, 600.0]
    from scipy.spatial import cKDTree

    dist, _ = cKDTree(hook).query(hooked.points_px)
    assert np.median(dist) < 0.3 and dist.max() < 2.0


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
@example(angle=0.8583649081616453, dx=0.3541382447621591, dy=0.5)  # found by hypothesis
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
    # a mode's error is its noise floor and the leakage of the measured end slopes, which the
    # pixel grid shifts with the angle: at angle 0.858, dx 0.354, dy 0.5 the end slopes differ
    # by ~1.7σ and every mode moves by ±4–6 floor σ in the alternating end-slope pattern
    noise = np.sqrt(fm.floor_m2[:20] + ref.floor_m2[:20] + fm.leakage_m2[:20] + ref.leakage_m2[:20])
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


# --------------------------------------------------------------------------------------------
# Detection on real scans (issue 12): noise floor, elongation, artefacts, background, settings
# --------------------------------------------------------------------------------------------

REAL = REALDATA / "images"


@pytest.mark.parametrize("sigma_counts", [0.5, 0.8, 1.0, 2.0, 5.0])
def test_noise_estimate_follows_the_noise_on_integer_grey_levels(sigma_counts):
    rng = np.random.default_rng(1)
    x = np.round(120 + rng.normal(0, sigma_counts, (300, 400))) / 255.0
    truth = np.std(x - 120 / 255.0)  # shot/read noise plus quantisation
    q = cl.infer_quantum(x)
    assert q == pytest.approx(1 / 255.0, rel=1e-9)
    est = cl.estimate_noise(x, quantum=q)
    assert est == pytest.approx(truth, rel=0.2 if sigma_counts < 0.8 else 0.05)
    # the plain MAD of integer differences is itself an integer number of levels
    d = np.diff(x * 255.0, axis=1)
    mad = 1.4826 * np.median(np.abs(d - np.median(d))) / np.sqrt(2)
    assert mad in (0.0, pytest.approx(1.4826 / np.sqrt(2))) or sigma_counts > 1.5


def test_infer_quantum():
    rng = np.random.default_rng(2)
    assert cl.infer_quantum(rng.integers(0, 65536, (50, 60)) / 65535.0) == pytest.approx(
        1 / 65535.0, rel=1e-6
    )
    assert cl.infer_quantum(rng.integers(0, 256, (50, 60)).astype(float)) == 1.0
    # no lattice (float data): the safe default of an 8-bit image of the same scale
    assert cl.infer_quantum(rng.uniform(0, 1, (50, 60))) == pytest.approx(1 / 255.0, rel=1e-3)
    assert cl.infer_quantum(np.full((10, 10), 0.5)) == pytest.approx(1 / 255.0)


def test_clipped_white_background_has_a_noise_floor():
    # background above full scale: 99 % of the pixels are 255 and every neighbour difference
    # there is 0 (before: noise 0, threshold 5e-12, a 14 px wide mask for a 4 px fiber)
    s = si.synth_image(seed=3, shape=(400, 1300), length_px=1100.0, width_px=4.0,
                       background=1.1, gradient=0.0, vignetting=0.0)  # fmt: skip
    assert np.mean(s.image == 255) > 0.95
    cls, det = _run(s)
    floor = 1 / 255.0 / np.sqrt(12.0)  # the background is ≈ 1.0 of full scale
    assert det.noise_sigma >= 0.99 * floor
    assert det.threshold > 1e-3
    assert len(cls) == 1 and det.excluded == []
    assert det.fibers[0].width_px < 10
    assert _rms_perp(cls[0], s.fibers[0]) < 0.05
    # the floor scales with the step of the data: given explicitly, it is used
    det16 = cl.detect_fibers(s.image / 255.0, quantum=4 / 255.0)
    assert det16.noise_sigma == pytest.approx(4 * det.noise_sigma, rel=0.02)


def _wavy():
    amps = np.zeros(8)
    amps[[2, 4]] = [18.0, -8.0]  # chord 120 px, arc 240 px
    return si.make_fiber(amps, 120.0, start_px=(140.0, 200.0), angle_rad=0.4, width_px=5.0,
                         pixel_size_m=1e-6)  # fmt: skip


def test_wavy_short_fiber_is_measured_not_a_blob():
    f = _wavy()
    arc = float(np.sum(np.hypot(*np.diff(f.points_px, axis=0).T)))
    s = si.render_fiber_image((400, 400), [f], rng=3)
    cls, det = _run(s)
    (cand,) = [c for c in det.candidates if c.area_px > 300]
    x0, y0, x1, y1 = cand.bbox
    # the old bounding-box tests called this a blob: diagonal < 150 px and diagonal²/area < 12
    assert np.hypot(x1 - x0, y1 - y0) < 150 and np.hypot(x1 - x0, y1 - y0) ** 2 / cand.area_px < 12
    assert cand.status == "fiber", cand.reason
    assert cand.length_px == pytest.approx(arc, rel=0.05)
    assert len(cls) == 1
    assert _rms_perp(cls[0], f) < 0.1
    assert cls[0].arc_length_px == pytest.approx(arc, rel=0.03)
    # blobs stay blobs and short things stay short
    assert cl._elongation(40.0, 40.0 * 30) < 12


def _clean(seed=5):
    # a clean sensor (0.5 grey levels of noise): a 1 % step is ~5 levels, far above it
    s = si.synth_image(seed=seed, shape=(600, 1300), length_px=1000.0, width_px=4.0,
                       gradient=0.0, vignetting=0.0, full_well_e=200000.0,
                       read_noise_e=2.0)  # fmt: skip
    return s, s.image.astype(float) / 255.0


@pytest.mark.parametrize("rows, cols", [(8, 875), (8, 1300), (40, 875)])
def test_brightness_step_along_the_border_is_not_a_fiber(rows, cols):
    s, im = _clean()
    im[-rows:, :cols] *= 0.99  # the last rows of the scan 1 % darker
    cls, det = cl.extract_centerlines(np.round(im * 255) / 255)
    assert len(cls) == 1 and _rms_perp(cls[0], s.fibers[0]) < 0.05
    # before issue 12: an 875–1300 px "fiber" excluded for touching the border; since issue 29
    # the band is named for what it is, an object along the border (drawn red, never measured)
    steps = [c for c in det.candidates if c.bbox[1] > 500 and c.area_px > 1000]
    assert steps and all(c.status != "fiber" for c in steps)
    assert any(c.reason.startswith("runs along the image border") for c in steps)
    assert all(cl.short_reason(c.reason) == "border" for c in det.excluded)


@pytest.mark.parametrize("rows, cols", [(80, 1300), (120, 875)])
def test_brightness_step_inside_the_image_is_not_a_fiber(rows, cols):
    s, im = _clean()
    im[-rows:, :cols] *= 0.99
    cls, det = cl.extract_centerlines(np.round(im * 255) / 255)
    # before: the band the step leaves in the contrast was traced as 1–3 "fibers"
    assert len(cls) == 1 and _rms_perp(cls[0], s.fibers[0]) < 0.05
    assert det.excluded == []
    assert any(c.reason.startswith("illumination step") for c in det.candidates)
    assert cl.short_reason(next(c.reason for c in det.candidates
                                if c.reason.startswith("illumination"))) == "step"  # fmt: skip


def _height_map():
    f = si.make_fiber(np.zeros(5), 900.0, start_px=(150.0, 250.0), angle_rad=0.05, width_px=6.0,
                      pixel_size_m=1e-6)  # fmt: skip
    s = si.render_fiber_image((500, 1200), [f], rng=2, background=0.5, gradient=0.0,
                              vignetting=0.0)  # fmt: skip
    # a float height map: 0 on the glass, up to ~0.5 on the fiber (before: 22 % of the pixels
    # ended up in the mask, no fiber, no error)
    return (0.5 - s.image / 255.0) * 2 + np.random.default_rng(0).normal(0, 0.002, s.image.shape)


@pytest.mark.parametrize("offset, match", [(0.0, "near 0"), (-0.3, "≤ 0")])
def test_background_at_or_below_zero_is_refused(offset, match):
    hm = _height_map() + offset
    for polarity in ("light", "dark"):
        with pytest.raises(InputError, match=match):
            cl.extract_centerlines(hm, polarity=polarity)
    # the same map on a positive base is a light-fiber image like any other
    cls, _ = cl.extract_centerlines(hm + 1.0, polarity="light")
    assert len(cls) == 1


def test_black_surround_is_refused():
    s = si.synth_image(seed=4, width_px=4.0, **FAST)
    yy, xx = np.mgrid[: s.image.shape[0], : s.image.shape[1]]
    field = np.hypot((xx - 650) / 650, (yy - 200) / 200) < 1.0  # a field stop
    with pytest.raises(InputError, match="falls below 5 %"):
        cl.extract_centerlines(s.image / 255.0 * field)


def test_min_length_and_max_width_settings():
    f = _straight((100.0, 150.0), 0.1, 300.0, 5.0)
    s = si.render_fiber_image((300, 600), [f], rng=4)
    cls, det = _run(s)
    # the mask's mean width (area / skeleton length) is the fiber blurred and thresholded
    length, width = det.fibers[0].length_px, det.fibers[0].width_px
    assert 290 < length < 310 and 5 < width < 12
    cls, det = _run(s, min_length_px=400.0)
    (cand,) = [c for c in det.candidates if c.area_px > 300]
    assert cls == [] and cand.reason.startswith("too short") and "400" in cand.reason
    assert cl.short_reason(cand.reason) == f"short {length:.0f}px"
    cls, det = _run(s, max_width_px=0.5 * width)
    (cand,) = [c for c in det.candidates if c.area_px > 300]
    assert cls == [] and cand.reason.startswith("too wide")
    assert cl.short_reason(cand.reason) == f"wide {width:.1f}px"
    assert len(_run(s, min_length_px=0.9 * length, max_width_px=1.2 * width)[0]) == 1


def test_qc_overlay_labels_every_excluded_object_and_counts_the_rejected():
    a = si.make_fiber(np.zeros(5), 800.0, start_px=(100.0, 200.0), angle_rad=0.0, width_px=4.0,
                      pixel_size_m=1e-6)  # fmt: skip
    b = si.make_fiber(np.zeros(5), 300.0, start_px=(-50.0, 400.0), angle_rad=0.0, width_px=4.0,
                      pixel_size_m=1e-6)  # fmt: skip
    c = si.make_fiber(np.zeros(5), 100.0, start_px=(700.0, 400.0), angle_rad=0.3, width_px=4.0,
                      pixel_size_m=1e-6)  # fmt: skip
    s = si.render_fiber_image((500, 1000), [a, b, c], n_blobs=1, rng=2)
    cls, det = _run(s)
    others = [c for c in det.candidates if c.status != "fiber"]
    reasons = {cl.short_reason(c.reason) for c in others}
    assert {"border", "blob"} <= reasons and any(r.startswith("short ") for r in reasons), reasons
    side = 800
    f = side / 1000
    on, notes = cl.qc_overlay(s.image / 255.0, cls, det, max_side_px=side, return_notes=True)
    off = cl.qc_overlay(s.image / 255.0, cls, det, max_side_px=side, labels=False)
    assert on.shape == off.shape == (400, 800, 3)
    changed = np.any(on != off, axis=2)
    # issue 29: only candidate fibers are labelled; the rejected are counted in the legend
    assert [t for t, _, _ in notes.labels] == ["border"]
    n_blob = sum(cl.short_reason(c.reason) == "blob" for c in others)
    assert any(f"{n_blob} blob" in line for line in notes.legend), notes.legend
    assert any("1 too short" in line for line in notes.legend), notes.legend
    for cand in det.excluded:
        x, y = (int(v * f) for v in cand.path_px[len(cand.path_px) // 2])
        win = changed[max(0, y - 40) : y + 40, max(0, x - 10) : x + 200]
        rows = np.flatnonzero(win.any(axis=1))
        assert rows.size, cand.reason
        assert rows.max() - rows.min() >= 10  # a label ≥ 12 px high: readable at 800 px
    legend = np.flatnonzero(changed.any(axis=1))
    assert legend.size and (legend.min() < 40 or legend.max() > 360)  # in a corner
    # the measured fiber is still drawn in green, the border one in red
    g = on[int(200 * f), int(500 * f)]
    assert g[1] > 150 and g[2] < 120


@needs_realdata("images/027_demo_nocurv.tiff")
def test_real_straight_hairs_all_traced():
    from fiberlab.io.images import read_image

    img, _ = read_image(REAL / "027_demo_nocurv.tiff")
    cls, det = cl.extract_centerlines(img)
    assert len(cls) == 8 and det.excluded == []
    assert all(c.status == "rejected" and c.area_px < 300 for c in det.candidates
               if c.status != "fiber")  # fmt: skip
    # over-exposed: the background clips at 255 (99 % of the pixels).  Before: noise 0,
    # threshold 3e-7, 5–6 of the 8 hairs traced; now all 8.
    for gain in (1.1, 1.2):
        over = np.clip(np.round(img * gain / np.median(img) * 250), 0, 255) / 255.0
        assert np.mean(over == 1.0) > 0.95
        cls, det = cl.extract_centerlines(over)
        assert det.noise_sigma > 1e-3 and det.threshold > 1e-3
        assert len(cls) == 8 and det.excluded == []
    # as a "height map" (the hairs high on a zero background) it is refused with the reason
    with pytest.raises(InputError, match="background level"):
        cl.extract_centerlines(np.median(img) - img, polarity="light")


@needs_realdata("images/004_demo_curv.tiff")
def test_real_curved_hairs_traced_or_excluded_with_reasons():
    from fiberlab.io.images import read_image

    img, _ = read_image(REAL / "004_demo_curv.tiff")
    cls, det = cl.extract_centerlines(img)
    # the hair that folds back (a hook) is an open curve: traced (before: 8, excluded as hook)
    assert len(cls) == 9
    short = sorted(cl.short_reason(c.reason) for c in det.excluded)
    assert short == ["border", "crossing"]
    rejected = [c for c in det.candidates if c.status == "rejected"]
    # the hair cut by the bottom border is too short to be a fiber, not a speck
    assert any(c.reason.startswith("too short") and c.area_px > 1000 for c in rejected)
    out = cl.qc_overlay(img, cls, det, max_side_px=1600)
    assert max(out.shape[:2]) == 1600
    # every hair is a line, not a step: its two flanks agree far within the 0.15 limit
    sm = cv2.GaussianBlur(det.signal, (0, 0), 1.0)
    for c in det.candidates:
        if c.status != "rejected":
            assert abs(cl._flank_asymmetry(sm, c.path_px, c.width_px)) < 0.02
