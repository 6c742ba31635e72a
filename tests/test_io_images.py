"""Safe image reading: formats, scaling, and a clear InputError naming the file for bad input."""

import struct
import time
import zlib

import cv2
import numpy as np
import pytest
from helpers import encode_image, png_bomb

import fiberlab.io.images as images
from fiberlab.errors import InputError
from fiberlab.io.images import (
    DEFAULT_MAX_MEGAPIXELS,
    check_container,
    image_dimensions,
    read_image,
)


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


# --- image size bombs, header dimensions, BMP, no file content in messages (issue 11) ---------


def _patch_png_dims(data, w, h):
    ihdr = bytearray(data[8 : 8 + 25])
    ihdr[8:16] = struct.pack(">II", w, h)
    ihdr[21:25] = struct.pack(">I", zlib.crc32(bytes(ihdr[4:21])) & 0xFFFFFFFF)
    return data[:8] + bytes(ihdr) + data[33:]


def _patch_jpeg_dims(data, w, h):
    pos = 2
    while True:
        marker, seglen = data[pos + 1], struct.unpack(">H", data[pos + 2 : pos + 4])[0]
        if 0xC0 <= marker <= 0xC2:
            return data[: pos + 5] + struct.pack(">HH", h, w) + data[pos + 9 :]
        pos += 2 + seglen


def _patch_tiff_dims(data, w, h):
    out = bytearray(data)
    bo = "<" if data[:2] == b"II" else ">"
    ifd = struct.unpack(bo + "I", data[4:8])[0]
    for i in range(struct.unpack(bo + "H", data[ifd : ifd + 2])[0]):
        e = ifd + 2 + 12 * i
        tag, typ = struct.unpack(bo + "HH", data[e : e + 4])
        if tag in (256, 257):
            out[e + 8 : e + 12] = struct.pack(bo + ("HH" if typ == 3 else "I"),
                                              *((w if tag == 256 else h, 0) if typ == 3 else
                                                (w if tag == 256 else h,)))  # fmt: skip
    return bytes(out)


def _no_decode(monkeypatch):
    calls = []

    def fake(*a, **k):
        calls.append(1)
        raise AssertionError("cv2.imdecode must not be called for a refused image")

    monkeypatch.setattr(images.cv2, "imdecode", fake)
    return calls


_SMALL = {
    "png": lambda a: encode_image(".png", a),
    "jpeg": lambda a: encode_image(".jpg", a, cv2.IMWRITE_JPEG_QUALITY, 95),
    "tiff": lambda a: encode_image(".tif", a),
    "bmp": lambda a: encode_image(".bmp", a),
}


@pytest.fixture
def odd():
    rng = np.random.default_rng(3)
    return (rng.random((23, 37)) * 200 + 20).astype(np.uint8)


@pytest.mark.parametrize("fmt", ["png", "jpeg", "tiff", "bmp"])
@pytest.mark.parametrize("colour", [False, True])
def test_image_dimensions_match_decoded(odd, fmt, colour):
    a = np.dstack([odd, odd // 2, odd // 3]) if colour else odd
    data = _SMALL[fmt](a)
    assert check_container(data) == fmt
    dec = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    assert image_dimensions(data) == (dec.shape[1], dec.shape[0]) == (37, 23)


def test_image_dimensions_16bit_and_top_down_bmp(odd):
    assert image_dimensions(encode_image(".png", odd.astype(np.uint16) * 250)) == (37, 23)
    assert image_dimensions(encode_image(".tif", odd.astype(np.uint16) * 250)) == (37, 23)
    bmp = bytearray(encode_image(".bmp", odd))
    bmp[22:26] = struct.pack("<i", -23)  # rows stored top-down
    assert image_dimensions(bytes(bmp)) == (37, 23)


@pytest.mark.parametrize("fmt", ["png", "png-patched", "jpeg", "tiff"])
def test_size_bomb_refused_by_name_before_decode(tmp_path, monkeypatch, odd, fmt):
    if fmt == "png":
        data = png_bomb()
    elif fmt == "png-patched":
        data = _patch_png_dims(encode_image(".png", odd), 30000, 30000)
    elif fmt == "jpeg":
        data = _patch_jpeg_dims(_SMALL["jpeg"](odd), 30000, 30000)
    else:
        data = _patch_tiff_dims(encode_image(".tif", odd), 30000, 30000)
    assert len(data) < 2_000_000 and image_dimensions(data) == (30000, 30000)
    p = tmp_path / f"bomb.{fmt}"
    p.write_bytes(data)
    calls = _no_decode(monkeypatch)
    t = time.perf_counter()
    with pytest.raises(InputError) as exc:
        read_image(p)
    assert time.perf_counter() - t < 0.5
    msg = str(exc.value)
    assert str(p) in msg and "30000×30000" in msg and "900.0 megapixels" in msg
    assert f"{DEFAULT_MAX_MEGAPIXELS:g}-megapixel" in msg and "[shapes] max_megapixels" in msg
    assert not calls


def test_max_megapixels_none_disables_the_check(tmp_path, monkeypatch, odd):
    p = tmp_path / "small.png"
    cv2.imwrite(str(p), odd)
    with pytest.raises(InputError, match=r"37×23 px .*max_megapixels"):
        read_image(p, max_megapixels=0.0005)  # 500 px
    img, _ = read_image(p, max_megapixels=None)
    assert img.shape == (23, 37)
    # with no limit, a bomb goes on to the decoder
    q = tmp_path / "bomb.png"
    q.write_bytes(png_bomb())
    monkeypatch.setattr(images.cv2, "imdecode", lambda *a: None)
    with pytest.raises(InputError, match="could not decode"):
        read_image(q, max_megapixels=None)
    with pytest.raises(ValueError):
        read_image(p, max_megapixels=0)


def test_decoded_size_is_guarded_too(tmp_path, monkeypatch, odd):
    p = tmp_path / "liar.png"
    cv2.imwrite(str(p), odd)
    monkeypatch.setattr(images.cv2, "imdecode", lambda *a: np.zeros((2000, 1000), np.uint8))
    with pytest.raises(InputError, match=r"1000×2000 px \(as decoded\).*max_megapixels"):
        read_image(p, max_megapixels=1)
    with pytest.raises(InputError, match="header says 37×23 px"):
        read_image(p, max_megapixels=None)


def test_huge_file_refused_before_reading(tmp_path, monkeypatch):
    p = tmp_path / "huge.png"
    with open(p, "wb") as fh:
        fh.write(b"\x89PNG\r\n\x1a\n")
        fh.truncate(40 << 20)  # sparse: 40 MiB, more than a 1-megapixel budget allows
    monkeypatch.setattr(images.Path, "read_bytes", lambda self: pytest.fail("file was read"))
    with pytest.raises(InputError) as exc:
        read_image(p, max_megapixels=1)
    msg = str(exc.value)
    assert str(p) in msg and "40 MiB" in msg and "not read" in msg and "max_megapixels" in msg


def test_bmp_round_trip_grey_and_colour(tmp_path, odd):
    p = tmp_path / "g.bmp"
    cv2.imwrite(str(p), odd)
    img, meta = read_image(p)
    assert meta.format == "bmp" and meta.channels == 1 and meta.bit_depth == 8
    np.testing.assert_array_equal(img, odd / 255.0)
    bgr = np.dstack([odd, odd // 2, odd // 3])
    cv2.imwrite(str(p), bgr)
    img, meta = read_image(p)
    assert meta.format == "bmp" and meta.channels == 3 and meta.shape == (23, 37, 3)
    expect = (0.114 * bgr[..., 0] + 0.587 * bgr[..., 1] + 0.299 * bgr[..., 2]) / 255
    np.testing.assert_allclose(img, expect, atol=1e-12)


@pytest.mark.parametrize("colour", [False, True])
@pytest.mark.parametrize("keep", [20, 0.5, 0.9, 0.995])
def test_truncated_bmp_refused(tmp_path, grey8, colour, keep):
    a = cv2.resize(grey8, (401, 299))
    p = tmp_path / "t.bmp"
    cv2.imwrite(str(p), np.dstack([a, a, a // 2]) if colour else a)
    data = p.read_bytes()
    p.write_bytes(data[: keep if isinstance(keep, int) else int(len(data) * keep)])
    _assert_error(p, "truncated", "bmp")


def test_bmp_bad_fields_refused(tmp_path, odd):
    good = encode_image(".bmp", odd)
    p = tmp_path / "b.bmp"
    bad_offset = bytearray(good)
    bad_offset[10:14] = struct.pack("<I", len(good) + 5)
    p.write_bytes(bytes(bad_offset))
    _assert_error(p, "offset")
    # the size field claims more than the file holds (after a cut in the padding)
    big = bytearray(good)
    big[2:6] = struct.pack("<I", len(good) + 100)
    p.write_bytes(bytes(big))
    _assert_error(p, "truncated")
    # a huge declared image cannot fit the file: refused before decode
    huge = bytearray(good)
    huge[18:26] = struct.pack("<ii", 30000, 30000)
    p.write_bytes(bytes(huge))
    _assert_error(p, "truncated")


def test_messages_never_quote_file_contents(tmp_path, odd):
    p = tmp_path / "junk.png"
    p.write_bytes(b"SECRET-token=abc123 not an image")
    msg = _assert_error(p, "not a png, jpeg, tiff or bmp", "unknown file signature")
    assert "SECRET" not in msg and "abc" not in msg
    # a private chunk with a bad CRC is reported by position, not by its (file-chosen) name
    data = encode_image(".png", odd)
    body = b"secret payload"
    chunk = struct.pack(">I", len(body)) + b"xSEC" + body + b"\0\0\0\0"
    p.write_bytes(data[:33] + chunk + data[33:])
    msg = _assert_error(p, "crc", "byte 33")
    assert "xSEC" not in msg and "secret" not in msg
    # a truncated standard chunk is still named
    p.write_bytes(data[:60])
    assert "IDAT" in _assert_error(p, "truncated")


def test_unreadable_headers(odd):
    png = encode_image(".png", odd)
    with pytest.raises(InputError, match="unreadable PNG header"):
        image_dimensions(png[:8] + png[33:])  # no IHDR first
    with pytest.raises(InputError, match="empty image"):
        image_dimensions(_patch_png_dims(png, 0, 23))
    with pytest.raises(InputError, match="unreadable JPEG header"):
        image_dimensions(b"\xff\xd8\xff\xda\x00\x02")  # scan before any frame header
    with pytest.raises(InputError, match="unreadable TIFF header"):
        image_dimensions(b"II*\x00\x08\x00\x00\x00\x00\x00")  # directory without entries
    with pytest.raises(InputError, match="unreadable BMP header"):
        image_dimensions(b"BM" + b"\0" * 10)
    with pytest.raises(InputError, match="unknown file signature"):
        image_dimensions(b"GIF89a")
