"""PNG encoding and decoding in numpy and zlib (8-bit, non-interlaced), so reading a photo or
writing a picture needs no imaging library."""
from __future__ import annotations

import os
import struct
import zlib

import numpy as np

from ..errors import GpdInputError
from .files import read_bytes

_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_CHANNELS = {0: 1, 2: 3, 4: 2, 6: 4}  # colour type -> samples per pixel (8-bit only)


def _chunk(kind: bytes, payload: bytes) -> bytes:
    return struct.pack(">I", len(payload)) + kind + payload + struct.pack(">I", zlib.crc32(kind + payload))


def _paeth(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    p = a + b - c
    pa, pb, pc = np.abs(p - a), np.abs(p - b), np.abs(p - c)
    return np.where((pa <= pb) & (pa <= pc), a, np.where(pb <= pc, b, c))


def encode_png(image: np.ndarray, filter_type: int | None = None) -> bytes:
    """PNG bytes for an (H, W, 3) uint8 RGB image (8-bit, non-interlaced).

    ``filter_type`` 0..4 (None, Sub, Up, Average, Paeth) filters every row the same way; None picks
    per row the filter with the smallest sum of absolute signed residuals (the usual heuristic).
    """
    img = np.asarray(image)
    if img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != 3 or img.shape[0] < 1 or img.shape[1] < 1:
        raise ValueError(f"encode_png needs an (H, W, 3) uint8 image, got {img.shape} {img.dtype}")
    h, w, bpp = img.shape[0], img.shape[1], 3
    x = img.reshape(h, w * bpp).astype(np.int16)
    a = np.zeros_like(x)
    a[:, bpp:] = x[:, :-bpp]
    b = np.zeros_like(x)
    b[1:] = x[:-1]
    c = np.zeros_like(x)
    c[1:, bpp:] = x[:-1, :-bpp]
    candidates = np.stack([x, x - a, x - b, x - (a + b) // 2, x - _paeth(a, b, c)]) % 256  # (5, H, S)
    if filter_type is None:
        signed = np.where(candidates > 127, 256 - candidates, candidates)
        choice = np.argmin(signed.sum(axis=2), axis=0)
    else:
        if filter_type not in (0, 1, 2, 3, 4):
            raise ValueError(f"PNG filter type {filter_type} is not 0..4")
        choice = np.full(h, filter_type)
    rows = candidates[choice, np.arange(h)].astype(np.uint8)
    raw = np.concatenate([choice.astype(np.uint8)[:, None], rows], axis=1).tobytes()
    ihdr = struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)
    return (_PNG_SIGNATURE + _chunk(b"IHDR", ihdr) + _chunk(b"IDAT", zlib.compress(raw, 6))
            + _chunk(b"IEND", b""))


def _unfilter_sequential(kind: int, f: bytes, prev: bytes, bpp: int) -> bytearray:
    """Average (3) or Paeth (4) reconstruction of one row; these depend on the reconstructed left
    neighbour, so they run byte by byte."""
    out = bytearray(len(f))
    if kind == 3:
        for i in range(len(f)):
            left = out[i - bpp] if i >= bpp else 0
            out[i] = (f[i] + ((left + prev[i]) >> 1)) & 0xFF
    else:
        for i in range(len(f)):
            if i >= bpp:
                left, up, ul = out[i - bpp], prev[i], prev[i - bpp]
            else:
                left, up, ul = 0, prev[i], 0
            p = left + up - ul
            pa, pb, pc = abs(p - left), abs(p - up), abs(p - ul)
            pred = left if pa <= pb and pa <= pc else (up if pb <= pc else ul)
            out[i] = (f[i] + pred) & 0xFF
    return out


def decode_png(data: bytes, name: str = "<png>") -> np.ndarray:
    """Decode PNG bytes (8-bit greyscale, grey+alpha, RGB or RGBA, non-interlaced, any of the five
    filter types) to an (H, W, 3) uint8 RGB array; alpha is dropped, grey is replicated.
    GpdInputError naming ``name`` for anything else."""
    if data[:8] != _PNG_SIGNATURE:
        raise GpdInputError(f"{name}: not a PNG file")
    pos, ihdr, idat = 8, None, []
    while pos + 12 <= len(data):
        (length,) = struct.unpack(">I", data[pos:pos + 4])
        kind = data[pos + 4:pos + 8]
        payload = data[pos + 8:pos + 8 + length]
        (crc,) = struct.unpack(">I", data[pos + 8 + length:pos + 12 + length] or b"\0\0\0\0")
        if len(payload) != length or zlib.crc32(kind + payload) != crc:
            raise GpdInputError(f"{name}: corrupt PNG chunk {kind!r}")
        pos += 12 + length
        if kind == b"IHDR":
            ihdr = struct.unpack(">IIBBBBB", payload)
        elif kind == b"IDAT":
            idat.append(payload)
        elif kind == b"IEND":
            break
    if ihdr is None or not idat:
        raise GpdInputError(f"{name}: PNG without IHDR or IDAT")
    w, h, depth, ctype, comp, filt, interlace = ihdr
    if depth != 8 or ctype not in _CHANNELS or comp != 0 or filt != 0 or interlace != 0:
        raise GpdInputError(f"{name}: unsupported PNG (bit depth {depth}, colour type {ctype}, "
                            f"interlace {interlace}); need 8-bit grey/RGB/RGBA, non-interlaced")
    bpp = _CHANNELS[ctype]
    stride = w * bpp
    try:
        raw = zlib.decompress(b"".join(idat))
    except zlib.error as e:
        raise GpdInputError(f"{name}: corrupt PNG data ({e})") from None
    if len(raw) < h * (stride + 1):
        raise GpdInputError(f"{name}: PNG data too short")
    rows = np.frombuffer(raw, np.uint8, count=h * (stride + 1)).reshape(h, stride + 1)
    out = np.empty((h, stride), np.uint8)
    prev = np.zeros(stride, np.uint8)
    for y in range(h):
        kind, f = int(rows[y, 0]), rows[y, 1:]
        if kind == 0:
            cur = f
        elif kind == 1:
            cur = np.cumsum(f.reshape(w, bpp), axis=0, dtype=np.uint8).reshape(stride)
        elif kind == 2:
            cur = f + prev  # uint8 arithmetic wraps modulo 256
        elif kind in (3, 4):
            cur = np.frombuffer(_unfilter_sequential(kind, f.tobytes(), prev.tobytes(), bpp), np.uint8)
        else:
            raise GpdInputError(f"{name}: bad PNG filter type {kind} in row {y}")
        out[y] = cur
        prev = out[y]
    px = out.reshape(h, w, bpp)
    if bpp in (1, 2):
        return np.repeat(px[:, :, :1], 3, axis=2)
    return np.ascontiguousarray(px[:, :, :3])


def read_png(path) -> np.ndarray:
    """Read an 8-bit RGB/RGBA (or grey) non-interlaced PNG file as (H, W, 3) uint8 RGB."""
    path = os.fspath(path)
    return decode_png(read_bytes(path, "PNG file"), path)
