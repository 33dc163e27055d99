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
from .atomic import write_atomic
from .files import read_bytes

_TYPES = {("F", 4): "<f4", ("F", 8): "<f8", ("U", 1): "<u1", ("U", 2): "<u2", ("U", 4): "<u4",
          ("U", 8): "<u8", ("I", 1): "<i1", ("I", 2): "<i2", ("I", 4): "<i4", ("I", 8): "<i8"}
_DATA_KINDS = ("ascii", "binary", "binary_compressed")
# LZF's best case: a 3-byte back reference (ctrl, length, offset) that expands to 264 bytes.
_LZF_MAX_RATIO = 88
_LZF_MAX_LITERAL = 32
_LZF_MAX_OFFSET = 1 << 13
_LZF_MAX_MATCH = 2 + 7 + 255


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


def lzf_compress(data: bytes) -> bytes:
    """Compress ``data`` into an LZF block (liblzf's format) that :func:`lzf_decompress` reads.

    A greedy compressor: a hash table maps each 3-byte string to where it was last seen; a match
    (3 to 264 bytes, at most 8192 bytes back, possibly overlapping the bytes it produces) becomes a
    back reference, everything else literal runs of at most 32 bytes. The result may be longer
    than ``data`` for incompressible input (by 1 byte in 32). ``b""`` compresses to ``b""``.
    """
    data = bytes(data)
    n = len(data)
    out = bytearray()
    lit_start = 0
    table: dict[bytes, int] = {}

    def flush_literals(end: int) -> None:
        for start in range(lit_start, end, _LZF_MAX_LITERAL):
            chunk = data[start:min(start + _LZF_MAX_LITERAL, end)]
            out.append(len(chunk) - 1)
            out.extend(chunk)

    ip = 0
    while ip + 2 < n:
        key = data[ip:ip + 3]
        ref = table.get(key)
        table[key] = ip
        if ref is None or ip - ref > _LZF_MAX_OFFSET:
            ip += 1
            continue
        max_len = min(_LZF_MAX_MATCH, n - ip)
        length = 3
        while length < max_len and data[ref + length] == data[ip + length]:
            length += 1
        flush_literals(ip)
        off = ip - ref - 1
        enc = length - 2
        if enc < 7:
            out.append((enc << 5) | (off >> 8))
        else:
            out.append((7 << 5) | (off >> 8))
            out.append(enc - 7)
        out.append(off & 0xFF)
        for j in range(ip + 1, min(ip + length, n - 2)):
            table[data[j:j + 3]] = j
        ip += length
        lit_start = ip
    flush_literals(n)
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
    """Read a PCD file. Raises :class:`GpdInputError` naming ``path`` on any malformation.

    Each field keeps the dtype its header declares (SIZE and TYPE), whatever the DATA kind.
    """
    raw = read_bytes(path, "PCD file")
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
        points = int(header["POINTS"][0]) if "POINTS" in header else None
    except (KeyError, ValueError, IndexError):
        raise GpdInputError(f"{path}: malformed PCD header (FIELDS/SIZE/TYPE/WIDTH/POINTS/DATA)") from None
    if not (len(names) == len(sizes) == len(types) == len(counts)):
        raise GpdInputError(f"{path}: malformed PCD header (FIELDS, SIZE, TYPE, COUNT differ in length)")
    if width < 0 or height < 0:
        raise GpdInputError(f"{path}: malformed PCD header (WIDTH {width}, HEIGHT {height} must be >= 0)")
    if any(c < 1 for c in counts):
        raise GpdInputError(f"{path}: malformed PCD header (COUNT {counts} must be >= 1)")
    n = width * height
    if points is not None and points != n:
        raise GpdInputError(f"{path}: malformed PCD header (POINTS {points} != WIDTH*HEIGHT {n})")
    try:
        vp = np.array([float(v) for v in header.get("VIEWPOINT", "0 0 0 1 0 0 0".split())], dtype=np.float64)
    except ValueError:
        raise GpdInputError(f"{path}: malformed VIEWPOINT (needs 7 numbers)") from None
    if vp.shape != (7,):
        raise GpdInputError(f"{path}: malformed VIEWPOINT (needs 7 numbers)")
    try:
        dtypes = [np.dtype(_TYPES[(t, s)]) for t, s in zip(types, sizes)]
    except KeyError:
        raise GpdInputError(f"{path}: unsupported PCD field type/size {list(zip(types, sizes))}") from None
    # "_" fields are padding in PCL; make their names unique so the structured dtype is valid.
    uniq = [f"{nm}__pad{i}" if nm == "_" else nm for i, nm in enumerate(names)]
    if len(set(uniq)) != len(uniq):
        raise GpdInputError(f"{path}: malformed PCD header (repeated field names {names})")
    body = raw[offset:]
    fields: dict[str, np.ndarray] = {}
    if data_kind == "ascii":
        ncols = sum(counts)
        text = body.split()
        if len(text) < n * ncols:
            raise GpdInputError(f"{path}: truncated PCD (ascii data has {len(text)} values, header says {n * ncols})")
        table = np.array(text[:n * ncols], dtype=np.bytes_).reshape(n, ncols)
        col = 0
        for nm, dt, c in zip(uniq, dtypes, counts):
            vals = table[:, col] if c == 1 else table[:, col:col + c]
            try:
                fields[nm] = _parse_ascii_column(vals, dt)
            except (ValueError, OverflowError):
                raise GpdInputError(f"{path}: malformed PCD (ascii field '{nm}' is not {dt.name})") from None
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
        if raw_size > _LZF_MAX_RATIO * comp_size:
            raise GpdInputError(f"{path}: corrupt LZF data ({comp_size} bytes cannot hold {raw_size})")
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
        raise GpdInputError(f"{path}: unknown PCD DATA kind '{data_kind}' (expected one of {', '.join(_DATA_KINDS)})")
    for axis in "xyz":
        if axis not in fields:
            raise GpdInputError(f"{path}: PCD has no '{axis}' field (fields: {names})")
    return PcdData(fields, width, height, vp)


def _parse_ascii_column(tokens: np.ndarray, dtype: np.dtype) -> np.ndarray:
    """Byte-string tokens -> values of ``dtype``; integers are parsed as integers (exact for 64-bit
    ones), falling back to a float parse for writers that print them as ``1.0``."""
    if dtype.kind == "f":
        return tokens.astype(np.float64).astype(dtype)
    try:
        return tokens.astype(dtype)
    except ValueError:
        vals = tokens.astype(np.float64)
        info = np.iinfo(dtype)
        if not np.all(np.isfinite(vals) & (vals == np.round(vals)) & (vals >= info.min) & (vals <= info.max)):
            raise
        return vals.astype(dtype)


def _ascii_format(dtype: np.dtype) -> str:
    if dtype.kind == "f":
        return "%.9g" if dtype.itemsize == 4 else "%.17g"
    return "%d"


def write_pcd(path: str, fields: dict, width: int, height: int = 1, data: str = "binary",
              viewpoint=(0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)) -> None:
    """Write a PCD v0.7 file that :func:`read_pcd` (and PCL) reads back bit for bit.

    Args:
        path: the file to write; it is written to a temporary name in the same directory and
            renamed into place, so a failed write leaves no partial file.
        fields: name -> (N,) or (N, count) array, N = ``width * height``, in row-major point order;
            dtypes float32/float64, (u)int8/16/32/64 (stored little-endian). Names must be free of
            whitespace. Must include ``x``, ``y``, ``z`` for :func:`read_pcd` to accept the file.
        width, height: the organisation (height 1: unorganised).
        data: ``"ascii"``, ``"binary"`` (point-interleaved) or ``"binary_compressed"`` (each field's
            values for all points in turn, LZF-compressed as one block).
        viewpoint: (7,) sensor pose ``tx ty tz qw qx qy qz`` (metres, unit quaternion).

    Raises:
        ValueError: on fields of the wrong length or dtype, a bad ``data`` kind or viewpoint.
        GpdInputError: when ``path`` cannot be written (:func:`gpd.io.atomic.write_atomic`).
    """
    if data not in _DATA_KINDS:
        raise ValueError(f"data must be one of {_DATA_KINDS}, got {data!r}")
    width, height = int(width), int(height)
    if width < 0 or height < 0:
        raise ValueError(f"width and height must be >= 0, got {width}, {height}")
    n = width * height
    vp = np.asarray(viewpoint, dtype=np.float64).reshape(-1)
    if vp.shape != (7,):
        raise ValueError(f"viewpoint must have 7 numbers, got {vp.shape}")
    if not fields:
        raise ValueError("no fields to write")
    names, cols = [], []
    for name, arr in fields.items():
        name = str(name)
        if not name or any(ch.isspace() for ch in name):
            raise ValueError(f"field name {name!r} must be non-empty without whitespace")
        a = np.asarray(arr)
        if a.ndim not in (1, 2) or a.shape[0] != n or (a.ndim == 2 and a.shape[1] < 1):
            raise ValueError(f"field '{name}' must be ({n},) or ({n}, count), got {a.shape}")
        dt = a.dtype.newbyteorder("<") if a.dtype.byteorder == ">" else a.dtype
        code = {"f": "F", "u": "U", "i": "I"}.get(dt.kind)
        if code is None or (code, dt.itemsize) not in _TYPES:
            raise ValueError(f"field '{name}' has unsupported dtype {a.dtype}")
        names.append(name)
        cols.append(np.ascontiguousarray(a.reshape(n, -1), dtype=np.dtype(_TYPES[(code, dt.itemsize)])))
    if len(set(names)) != len(names):
        raise ValueError(f"repeated field names {names}")
    header = "\n".join([
        "# .PCD v0.7 - Point Cloud Data file format",
        "VERSION 0.7",
        "FIELDS " + " ".join(names),
        "SIZE " + " ".join(str(c.dtype.itemsize) for c in cols),
        "TYPE " + " ".join({"f": "F", "u": "U", "i": "I"}[c.dtype.kind] for c in cols),
        "COUNT " + " ".join(str(c.shape[1]) for c in cols),
        f"WIDTH {width}",
        f"HEIGHT {height}",
        "VIEWPOINT " + " ".join(repr(float(v)) for v in vp),
        f"POINTS {n}",
        f"DATA {data}",
        "",
    ]).encode("ascii")
    if data == "ascii":
        fmts = " ".join(" ".join([_ascii_format(c.dtype)] * c.shape[1]) for c in cols)
        lines = []
        for i in range(n):
            row = tuple(v for c in cols for v in (c[i].tolist()))
            lines.append(fmts % row)
        body = ("\n".join(lines) + ("\n" if lines else "")).encode("ascii")
    elif data == "binary":
        rec = np.empty(n, dtype=[(f"f{j}", c.dtype, (c.shape[1],)) for j, c in enumerate(cols)])
        for j, c in enumerate(cols):
            rec[f"f{j}"] = c
        body = rec.tobytes()
    else:
        raw = b"".join(c.tobytes() for c in cols)
        comp = lzf_compress(raw)
        body = struct.pack("<II", len(comp), len(raw)) + comp
    write_atomic(path, lambda f: f.write(header + body))
