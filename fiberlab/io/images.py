"""Read fiber photos (8/16-bit PNG, JPEG, TIFF; grey or colour) into float arrays, safely.

OpenCV alone is not a safe reader: it returns ``None`` for some broken files and silently fills
the missing part of a truncated JPEG (or some PNGs) with grey.  So the container is checked first
(PNG chunk CRCs and IEND, JPEG segment chain and EOI marker, TIFF strip/tile extents) and only
then decoded.  Every problem raises :class:`~fiberlab.errors.InputError` naming the file.
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from ..errors import InputError

__all__ = ["ImageMeta", "read_image", "check_container"]

#: Luminance weights for B, G, R (ITU-R BT.601, what cv2.COLOR_BGR2GRAY uses).
_BGR_WEIGHTS = np.array([0.114, 0.587, 0.299])


@dataclass(frozen=True)
class ImageMeta:
    """What :func:`read_image` found.

    Attributes
    ----------
    path : Path
    format : str
        ``"png"``, ``"jpeg"`` or ``"tiff"``.
    dtype : str
        Native sample type (``"uint8"``, ``"uint16"``, ``"float32"`` …).
    bit_depth : int
        Bits per sample of the native type (32 for float TIFF).
    shape : tuple
        Native array shape (H, W) or (H, W, C).
    channels : int
    full_scale : float
        The value that maps to 1.0 in the returned array (2^bits − 1 for integers).
    dynamic_range_counts : float
        Robust range (99.9th − 0.1th percentile) of the grey image in native counts.
    notes : tuple of str
        Conversions applied (colour → grey, alpha dropped, …).
    """

    path: Path
    format: str
    dtype: str
    bit_depth: int
    shape: tuple
    channels: int
    full_scale: float
    dynamic_range_counts: float
    notes: tuple = field(default=())


def read_image(path, *, min_dynamic_range_counts: float = 16.0) -> tuple[np.ndarray, ImageMeta]:
    """Read one image as a float64 grey array scaled to [0, 1] of the native full scale.

    Parameters
    ----------
    path : str or Path
    min_dynamic_range_counts : float
        Refuse images whose robust intensity range (99.9th − 0.1th percentile, native counts)
        is below this: nothing can be measured in them (e.g. a 16-bit file using 10 levels).

    Returns
    -------
    image : ndarray, float64, shape (H, W)
        Grey levels / full scale.  Colour is converted with BT.601 luminance weights.
    meta : ImageMeta

    Raises
    ------
    InputError
        Missing, empty, unknown-format, truncated or corrupt file, undecodable data, or a
        dynamic range too small to measure.
    """
    path = Path(path)
    if not path.exists():
        raise InputError("file does not exist", path)
    if not path.is_file():
        raise InputError("not a regular file", path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise InputError(f"cannot read file ({exc.strerror or exc})", path) from exc
    if len(data) == 0:
        raise InputError("empty file (0 bytes)", path)
    fmt = check_container(data, path)
    arr = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if arr is None or arr.size == 0:
        raise InputError(f"OpenCV could not decode this {fmt.upper()} file", path)
    notes = []
    native_shape = arr.shape
    channels = 1 if arr.ndim == 2 else arr.shape[2]
    if arr.dtype == np.uint8:
        bits, full = 8, 255.0
    elif arr.dtype == np.uint16:
        bits, full = 16, 65535.0
    elif arr.dtype in (np.float32, np.float64):
        bits, full = arr.dtype.itemsize * 8, 1.0
    else:
        raise InputError(f"unsupported sample type {arr.dtype}", path)
    grey = arr.astype(np.float64)
    if grey.ndim == 3:
        if channels == 4:
            alpha = grey[..., 3]
            if np.any(alpha != alpha.flat[0]):
                notes.append("alpha channel ignored")
            grey = grey[..., :3]
            channels = 4
        if grey.shape[2] == 3:
            b, g, r = grey[..., 0], grey[..., 1], grey[..., 2]
            if np.array_equal(b, g) and np.array_equal(g, r):
                grey = g
                notes.append("colour file with equal channels read as grey")
            else:
                grey = grey @ _BGR_WEIGHTS
                notes.append("colour converted to grey (BT.601 luminance)")
        elif grey.shape[2] == 2:  # grey + alpha
            grey = grey[..., 0]
            notes.append("alpha channel ignored")
        else:
            raise InputError(f"unsupported channel count {grey.shape[2]}", path)
    if not np.all(np.isfinite(grey)):
        raise InputError("image contains NaN or infinite samples", path)
    # a strided subsample (~2.5e5 pixels) gives the same percentiles at a fraction of the cost
    step = max(1, int(np.sqrt(grey.size / 250_000)))
    lo, hi = np.percentile(grey[::step, ::step], [0.1, 99.9])
    dyn = float(hi - lo)
    if bits <= 16 and dyn < min_dynamic_range_counts:
        raise InputError(
            f"dynamic range too small: {dyn:.0f} counts of {int(full)} between the 0.1st and "
            f"99.9th percentiles (need >= {min_dynamic_range_counts:g}); is the exposure right?",
            path,
        )
    if bits > 16 and dyn <= 0:
        raise InputError("image is constant", path)
    meta = ImageMeta(
        path=path,
        format=fmt,
        dtype=str(arr.dtype),
        bit_depth=bits,
        shape=tuple(native_shape),
        channels=channels,
        full_scale=full,
        dynamic_range_counts=dyn,
        notes=tuple(notes),
    )
    return grey / full, meta


def check_container(data: bytes, path=None) -> str:
    """Check the file structure and return ``"png"``, ``"jpeg"`` or ``"tiff"``.

    Raises
    ------
    InputError
        Unknown signature, or a truncated / corrupt container.
    """
    if data[:8] == b"\x89PNG\r\n\x1a\n":
        _check_png(data, path)
        return "png"
    if data[:2] == b"\xff\xd8":
        _check_jpeg(data, path)
        return "jpeg"
    if data[:4] in (b"II*\x00", b"MM\x00*"):
        _check_tiff(data, path)
        return "tiff"
    raise InputError(
        f"not a PNG, JPEG or TIFF file (starts with {data[:8]!r}, {len(data)} bytes)", path
    )


def _check_png(data: bytes, path):
    pos = 8
    seen_idat = False
    while True:
        if pos + 8 > len(data):
            raise InputError(f"truncated PNG: file ends at byte {len(data)} before IEND", path)
        length, ctype = struct.unpack(">I4s", data[pos : pos + 8])
        end = pos + 12 + length
        if end > len(data):
            raise InputError(
                f"truncated PNG: chunk {ctype.decode('latin-1')!r} needs {length} bytes, "
                f"file ends at byte {len(data)}",
                path,
            )
        crc = struct.unpack(">I", data[end - 4 : end])[0]
        if zlib.crc32(data[pos + 4 : end - 4]) & 0xFFFFFFFF != crc:
            raise InputError(f"corrupt PNG: CRC mismatch in chunk {ctype!r} at byte {pos}", path)
        seen_idat |= ctype == b"IDAT"
        if ctype == b"IEND":
            break
        pos = end
    if not seen_idat:
        raise InputError("PNG has no image data (IDAT)", path)


def _check_jpeg(data: bytes, path):
    # Walk the marker segments up to the start of scan, then require an EOI marker at the end
    # (trailing padding is tolerated): a truncated JPEG decodes "fine" in OpenCV, grey-filled.
    pos = 2
    n = len(data)
    while True:
        while pos < n and data[pos] == 0xFF and pos + 1 < n and data[pos + 1] == 0xFF:
            pos += 1  # fill bytes
        if pos + 4 > n or data[pos] != 0xFF:
            raise InputError(f"corrupt or truncated JPEG: bad marker at byte {pos}", path)
        marker = data[pos + 1]
        if marker == 0xD9:
            raise InputError("JPEG ends before any image data", path)
        if 0xD0 <= marker <= 0xD7 or marker == 0x01:
            pos += 2
            continue
        seglen = struct.unpack(">H", data[pos + 2 : pos + 4])[0]
        if pos + 2 + seglen > n:
            raise InputError(f"truncated JPEG: header segment at byte {pos} is cut", path)
        if marker == 0xDA:
            break
        pos += 2 + seglen
    tail = data[-64:].rstrip(b"\x00")
    if not tail.endswith(b"\xff\xd9"):
        raise InputError(
            "truncated JPEG: no end-of-image marker (OpenCV would grey-fill the missing part)",
            path,
        )


def _check_tiff(data: bytes, path):
    bo = "<" if data[:2] == b"II" else ">"
    n = len(data)
    if n < 8:
        raise InputError("truncated TIFF header", path)
    ifd = struct.unpack(bo + "I", data[4:8])[0]
    if ifd + 2 > n:
        raise InputError(f"truncated TIFF: first directory at byte {ifd} beyond file end", path)
    count = struct.unpack(bo + "H", data[ifd : ifd + 2])[0]
    if ifd + 2 + 12 * count > n:
        raise InputError("truncated TIFF: image directory is cut", path)
    tags = {}
    sizes = {1: 1, 3: 2, 4: 4, 16: 8}
    codes = {1: "B", 3: "H", 4: "I", 16: "Q"}
    for i in range(count):
        e = ifd + 2 + 12 * i
        tag, typ, cnt = struct.unpack(bo + "HHI", data[e : e + 8])
        if typ not in sizes:
            continue
        nbytes = sizes[typ] * cnt
        if nbytes <= 4:
            raw = data[e + 8 : e + 8 + nbytes]
        else:
            off = struct.unpack(bo + "I", data[e + 8 : e + 12])[0]
            if off + nbytes > n:
                raise InputError(f"truncated TIFF: tag {tag} data beyond file end", path)
            raw = data[off : off + nbytes]
        tags[tag] = struct.unpack(bo + codes[typ] * cnt, raw)
    for off_tag, cnt_tag in ((273, 279), (324, 325)):  # strips, tiles
        if off_tag in tags and cnt_tag in tags:
            ends = [o + c for o, c in zip(tags[off_tag], tags[cnt_tag], strict=False)]
            if max(ends) > n:
                raise InputError(
                    f"truncated TIFF: image data needs {max(ends)} bytes, file has {n}", path
                )
