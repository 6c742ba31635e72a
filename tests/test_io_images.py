"""Safe image reading: formats, scaling, and a clear InputError naming the file for bad input."""

import cv2
import numpy as np
import pytest

from fiberlab.errors import InputError
from fiberlab.io.images import read_image


@pytest.fixture
def grey8():
    rng = np.random.default_rng(0)
    return (rng.random((60, 80)) * 200 + 20).astype(np.uint8)


@pytest.mark.parametrize("ext", ["png", "tif", "jpg"])
def test_reads_8bit_formats(tmp_path, grey8, ext):
    p = tmp_path / f"a.{ext}"
    cv2.imwrite(str(p), grey8)
    img, meta = read_image(p)
    assert img.shape == grey8.shape and img.dtype == np.float64
    assert meta.bit_depth == 8 and meta.channels == 1
    tol = 0 if ext != "jpg" else 30 / 255
    assert np.max(np.abs(img - grey8 / 255.0)) <= tol + 1e-12


@pytest.mark.parametrize("ext", ["png", "tif"])
def test_reads_16bit(tmp_path, ext):
    a = (np.arange(60 * 80).reshape(60, 80) * 13).astype(np.uint16)
    p = tmp_path / f"b.{ext}"
    cv2.imwrite(str(p), a)
    img, meta = read_image(p)
    assert meta.bit_depth == 16 and meta.full_scale == 65535
    np.testing.assert_allclose(img, a / 65535.0)


def test_colour_is_converted_with_a_note(tmp_path, grey8):
    bgr = np.stack([grey8, grey8 // 2, grey8 // 3], axis=-1)
    p = tmp_path / "c.png"
    cv2.imwrite(str(p), bgr)
    img, meta = read_image(p)
    assert img.ndim == 2 and meta.channels == 3
    assert any("colour" in n for n in meta.notes)
    expect = (0.114 * bgr[..., 0] + 0.587 * bgr[..., 1] + 0.299 * bgr[..., 2]) / 255
    np.testing.assert_allclose(img, expect, atol=1e-12)


def _assert_error(p, *words):
    with pytest.raises(InputError) as exc:
        read_image(p)
    msg = str(exc.value)
    assert str(p) in msg
    for w in words:
        assert w in msg.lower()
    return msg


def test_missing_empty_directory_garbage(tmp_path):
    _assert_error(tmp_path / "nope.png", "does not exist")
    (tmp_path / "empty.png").write_bytes(b"")
    _assert_error(tmp_path / "empty.png", "empty")
    _assert_error(tmp_path, "not a regular file")
    (tmp_path / "junk.png").write_bytes(b"hello, this is not an image at all")
    _assert_error(tmp_path / "junk.png", "not a png")


@pytest.mark.parametrize("ext", ["png", "jpg", "tif"])
@pytest.mark.parametrize("keep", [0.5, 0.9, 0.995])
def test_truncated_files_are_refused(tmp_path, grey8, ext, keep):
    big = cv2.resize(grey8, (400, 300))
    p = tmp_path / f"t.{ext}"
    cv2.imwrite(str(p), big)
    data = p.read_bytes()
    p.write_bytes(data[: int(len(data) * keep)])
    _assert_error(p, "truncated")


def test_corrupt_png_crc(tmp_path, grey8):
    p = tmp_path / "crc.png"
    cv2.imwrite(str(p), grey8)
    data = bytearray(p.read_bytes())
    data[60] ^= 0xFF  # inside IDAT
    p.write_bytes(bytes(data))
    _assert_error(p, "crc")


def test_tiny_dynamic_range_16bit(tmp_path):
    rng = np.random.default_rng(1)
    a = (30000 + rng.integers(0, 6, (100, 100))).astype(np.uint16)
    p = tmp_path / "flat.tif"
    cv2.imwrite(str(p), a)
    _assert_error(p, "dynamic range")
    # the same scene with a usable range (still only ~1 % of full scale) is fine
    cv2.imwrite(str(p), (30000 + rng.integers(0, 600, (100, 100))).astype(np.uint16))
    read_image(p)


def test_constant_image(tmp_path):
    p = tmp_path / "const.png"
    cv2.imwrite(str(p), np.full((50, 50), 128, np.uint8))
    _assert_error(p, "dynamic range")
