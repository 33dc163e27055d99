"""PCD files (PCL's format): ascii, binary and binary_compressed (LZF), organised or not.

Reference: the PCD v0.7 file format of the Point Cloud Library. Fields are returned as a dict of
arrays, one row per point in file order (row-major for organised clouds), NaN points kept so that
the caller can count them against the header.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np

from ..errors import GpdInputError

_TYPES = {("F", 4): "<f4", ("F", 8): "<f8", ("U", 1): "<u1", ("U", 2): "<u2", ("U", 4): "<u4",
          ("U", 8): "<u8", ("I", 1): "<i1", ("I", 2): "<i2", ("I", 4): "<i4", ("I", 8): "<i8"}


@dataclass(frozen=True)
class PcdData:
    """What a PCD file holds.

    fields: name -> (points,) or (points, count) array of the file's dtype.
    width, height: the header's organisation (height > 1: organised, rows of ``width``).
    viewpoint: (7,) float64, the header's VIEWPOINT: tx ty tz qw qx qy qz (sensor pose).
    """

    fields: dict
    width: int
    height: int
    viewpoint: np.ndarray

    @property
    def num_points(self) -> int:
        return self.width * self.height


def lzf_decompress(data: bytes, out_size: int) -> bytes:
    """Decompress an LZF block (liblzf's format, as PCL writes it) into ``out_size`` bytes."""
    out = bytearray(out_size)
    ip, op, n = 0, 0, len(data)
    while ip < n:
        ctrl = data[ip]
        ip += 1
        if ctrl < 32:  # literal run of ctrl + 1 bytes
            length = ctrl + 1
            if ip + length > n or op + length > out_size:
                raise ValueError("corrupt LZF data (literal run past the end)")
            out[op:op + length] = data[ip:ip + length]
            ip += length
            op += length
        else:  # back reference
            length = ctrl >> 5
            if length == 7:
                if ip >= n:
                    raise ValueError("corrupt LZF data (truncated length)")
                length += data[ip]
                ip += 1
            if ip >= n:
                raise ValueError("corrupt LZF data (truncated offset)")
            ref = op - ((ctrl & 0x1F) << 8) - data[ip] - 1
            ip += 1
            length += 2
            if ref < 0 or op + length > out_size:
                raise ValueError("corrupt LZF data (bad back reference)")
            if ref + length <= op:
                out[op:op + length] = out[ref:ref + length]
            else:  # overlapping copy: repeat the period
                period = op - ref
                chunk = bytes(out[ref:op])
                reps = chunk * (length // period + 1)
                out[op:op + length] = reps[:length]
            op += length
    if op != out_size:
        raise ValueError(f"corrupt LZF data ({op} of {out_size} bytes)")
    return bytes(out)


def _parse_header(raw: bytes, path: str):
    header = {}
    pos = 0
    while True:
        end = raw.find(b"\n", pos)
        if end < 0:
            raise GpdInputError(f"{path}: malformed PCD (header ends before DATA)")
        line = raw[pos:end].decode("ascii", errors="replace").strip()
        pos = end + 1
        if not line or line.startswith("#"):
            continue
        key, _, rest = line.partition(" ")
        header[key.upper()] = rest.split()
        if key.upper() == "DATA":
            return header, pos


def read_pcd(path: str) -> PcdData:
    """Read a PCD file. Raises :class:`GpdInputError` naming ``path`` on any malformation."""
    try:
        with open(path, "rb") as f:
            raw = f.read()
    except FileNotFoundError:
        raise GpdInputError(f"{path}: no such file") from None
    if not raw.strip():
        raise GpdInputError(f"{path}: empty file")
    header, offset = _parse_header(raw, path)
    try:
        names = header["FIELDS"]
        sizes = [int(s) for s in header["SIZE"]]
        types = [t.upper() for t in header["TYPE"]]
        counts = [int(c) for c in header.get("COUNT", ["1"] * len(names))]
        width = int(header["WIDTH"][0])
        height = int(header.get("HEIGHT", ["1"])[0])
        data_kind = header["DATA"][0].lower()
    except (KeyError, ValueError, IndexError):
        raise GpdInputError(f"{path}: malformed PCD header (FIELDS/SIZE/TYPE/WIDTH/DATA)") from None
    if not (len(names) == len(sizes) == len(types) == len(counts)):
        raise GpdInputError(f"{path}: malformed PCD header (FIELDS, SIZE, TYPE, COUNT differ in length)")
    n = width * height
    if "POINTS" in header and int(header["POINTS"][0]) != n:
        raise GpdInputError(f"{path}: malformed PCD header (POINTS {header['POINTS'][0]} != WIDTH*HEIGHT {n})")
    vp = np.array([float(v) for v in header.get("VIEWPOINT", "0 0 0 1 0 0 0".split())], dtype=np.float64)
    if vp.shape != (7,):
        raise GpdInputError(f"{path}: malformed VIEWPOINT (needs 7 numbers)")
    try:
        dtypes = [np.dtype(_TYPES[(t, s)]) for t, s in zip(types, sizes)]
    except KeyError:
        raise GpdInputError(f"{path}: unsupported PCD field type/size {list(zip(types, sizes))}") from None
    # "_" fields are padding in PCL; make their names unique so the structured dtype is valid.
    uniq = [f"{nm}__pad{i}" if nm == "_" else nm for i, nm in enumerate(names)]
    body = raw[offset:]
    fields: dict[str, np.ndarray] = {}
    if data_kind == "ascii":
        ncols = sum(counts)
        text = body.split()
        if len(text) < n * ncols:
            raise GpdInputError(f"{path}: truncated PCD (ascii data has {len(text)} values, header says {n * ncols})")
        try:
            table = np.array(text[:n * ncols], dtype=np.float64).reshape(n, ncols)
        except ValueError:
            raise GpdInputError(f"{path}: malformed PCD (non-numeric ascii data)") from None
        col = 0
        for nm, dt, c in zip(uniq, dtypes, counts):
            vals = table[:, col:col + c]
            fields[nm] = (vals[:, 0] if c == 1 else vals).astype(dt if dt.kind == "f" else np.float64)
            col += c
    elif data_kind == "binary":
        rec = np.dtype([(nm, dt, (c,)) if c > 1 else (nm, dt) for nm, dt, c in zip(uniq, dtypes, counts)])
        if len(body) < n * rec.itemsize:
            raise GpdInputError(f"{path}: truncated PCD (binary data {len(body)} bytes, header says {n * rec.itemsize})")
        arr = np.frombuffer(body, dtype=rec, count=n)
        fields = {nm: np.array(arr[nm]) for nm in uniq}
    elif data_kind == "binary_compressed":
        if len(body) < 8:
            raise GpdInputError(f"{path}: truncated PCD (no compressed block sizes)")
        comp_size, raw_size = struct.unpack("<II", body[:8])
        expected = n * sum(dt.itemsize * c for dt, c in zip(dtypes, counts))
        if raw_size != expected:
            raise GpdInputError(f"{path}: malformed PCD (uncompressed size {raw_size}, header implies {expected})")
        if len(body) < 8 + comp_size:
            raise GpdInputError(f"{path}: truncated PCD (compressed block {len(body) - 8} of {comp_size} bytes)")
        try:
            buf = lzf_decompress(body[8:8 + comp_size], raw_size)
        except ValueError as e:
            raise GpdInputError(f"{path}: {e}") from None
        pos = 0  # column-major: each field's values for all points, one field after another
        for nm, dt, c in zip(uniq, dtypes, counts):
            nbytes = n * c * dt.itemsize
            vals = np.frombuffer(buf, dtype=dt, count=n * c, offset=pos)
            fields[nm] = np.array(vals.reshape(n, c)[:, 0] if c == 1 else vals.reshape(n, c))
            pos += nbytes
    else:
        raise GpdInputError(f"{path}: unknown PCD DATA kind '{data_kind}'")
    for axis in "xyz":
        if axis not in fields:
            raise GpdInputError(f"{path}: PCD has no '{axis}' field (fields: {names})")
    return PcdData(fields, width, height, vp)

