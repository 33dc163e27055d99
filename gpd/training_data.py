"""Streaming access to a dataset directory (``gpd/dataset``: ``manifest.json`` + one HDF5 shard
per object) for training and evaluation, without loading the images into memory.

A 200,000-exemplar 15-channel 60 px dataset is about 11 GB of raw uint8, so the images are read
as they are needed: :class:`DatasetIndex` reads only the small per-exemplar arrays (labels, view
index) to decide which rows of which shard belong to a split part, and :func:`iterate_batches`
reads the images in whole HDF5 chunks (the shards store 64 exemplars per gzip chunk, so reading
fewer rows than a chunk costs as much as reading all of it).

Channel subsets: a dataset of one channel layout serves training with any layout whose channels
it holds or can derive (:data:`gpd.encoding.layout.CHANNEL_LAYOUTS`; the "12", "3" and "1" layouts
are subsets of the "15", and "approach3" is two of its channels plus their per-pixel max), the
channels being picked by name or derived by :func:`gpd.encoding.layout.select_channels`, the
function the encoder uses too.
"""
from __future__ import annotations

import dataclasses
import os
import zlib
from dataclasses import dataclass
from typing import Iterator

import numpy as np

from .config import Config, ImageConfig
from .dataset.manifest import done_objects, manifest_path, read_manifest, split_mask
from .encoding.layout import CHANNEL_LAYOUTS, can_serve, layout_key, select_channels
from .errors import GpdInputError
from .types import HandGeometry

PARTS = ("train", "val", "all")
SPLITS = ("view", "object")


@dataclass(frozen=True)
class ShardPart:
    """The exemplars of one shard that belong to the part: ``rows`` (sorted int64 row indices
    into the shard) and their ``labels`` (int8); ``num_rows``: rows in the shard;
    ``chunk_rows``: exemplars per stored HDF5 chunk of the images (0 when not chunked)."""

    object: str
    path: str
    rows: np.ndarray
    labels: np.ndarray
    num_rows: int
    chunk_rows: int


class DatasetIndex:
    """Which exemplars (shard, row) of ``dataset_dir`` belong to ``part`` ("train", "val" or
    "all") of the split ``by`` ("view": the manifest's ``val_views`` of every object are held
    out; "object": its ``val_objects`` are held out whole), and which channels to serve.

    channels: the channel layout to serve (15, 12, 3, 1 or "approach3"; see
    :class:`~gpd.config.ImageConfig`), None for the dataset's own; when it differs from the
    dataset's, the channels are picked by name (:attr:`channel_index`) or derived
    (:meth:`select`), and a layout the dataset can neither pick nor derive (e.g. 15 from a
    12-channel set) is a GpdInputError.

    objects: when given, only the shards of these object names are kept (an object subset, e.g. one
    mesh collection); a name the dataset lacks is a GpdInputError. The split still applies.
    By default every done object is kept.

    Only the manifest and each shard's labels and view indices are read. Every problem (no
    manifest, a missing or unreadable shard, shapes that disagree with the manifest) is a
    one-line GpdInputError naming the file.

    Attributes: ``dataset_dir``, ``manifest``, ``part``, ``by``, ``shards`` (:class:`ShardPart`
    per done object, manifest order), ``dataset_channels`` (the stored layout), ``channels`` (the
    served layout, canonical as in :class:`~gpd.config.ImageConfig`), ``layout`` (its name),
    ``num_channels``, ``channel_names``, ``stored_channel_names``, ``channel_index`` (positions in
    the stored images of the served channels when they are a reordered or smaller subset; None
    when all are served in order or when some are derived), ``derived`` (whether some are),
    ``image_config`` (the dataset's image settings with the served layout), ``hand`` (the
    dataset's hand geometry), ``size`` (image edge, px).
    """

    def __init__(self, dataset_dir, part: str = "train", by: str = "view", channels: int | str | None = None,
                 objects=None):
        import h5py

        if part not in PARTS:
            raise GpdInputError(f"split part: must be one of {list(PARTS)}, got {part!r}")
        if by not in SPLITS:
            raise GpdInputError(f"split: must be one of {list(SPLITS)}, got {by!r}")
        dataset_dir = os.fspath(dataset_dir)
        if not os.path.isdir(dataset_dir):
            raise GpdInputError(f"{dataset_dir}: no such dataset directory")
        manifest = read_manifest(dataset_dir)
        mpath = manifest_path(dataset_dir)
        self.dataset_dir = dataset_dir
        self.manifest = manifest
        self.part = part
        self.by = by

        config = Config.from_dict(manifest.get("config") or {}, source=f"{mpath}: config")
        stored = manifest.get("channels", config.image.channels)
        try:
            stored = layout_key(stored)
        except ValueError:
            raise GpdInputError(f"{mpath}: unsupported channel layout {stored!r}") from None
        stored_names = list(manifest.get("channel_names") or CHANNEL_LAYOUTS[stored])
        if len(stored_names) != len(CHANNEL_LAYOUTS[stored]):
            raise GpdInputError(f"{mpath}: {len(stored_names)} channel names for the {stored} layout "
                                f"({len(CHANNEL_LAYOUTS[stored])} channels)")
        try:
            want = stored if channels is None else layout_key(channels)
        except ValueError:
            raise GpdInputError(f"channels: must be one of {', '.join(CHANNEL_LAYOUTS)}, got {channels!r}") from None
        names = CHANNEL_LAYOUTS[want]
        missing = can_serve(stored_names, names)
        if missing:
            raise GpdInputError(f"{dataset_dir}: a {_words(stored)} dataset cannot serve {_words(want)} "
                                f"images (it lacks {', '.join(missing)})")
        self.dataset_channels = stored
        self.channels = want
        self.layout = str(want)
        self.num_channels = len(names)
        self.channel_names = tuple(names)
        self.stored_channel_names = tuple(stored_names)
        self.derived = any(n not in stored_names for n in names)
        index = None if self.derived else tuple(stored_names.index(n) for n in names)
        self.channel_index = None if index == tuple(range(len(stored_names))) else index
        self.hand: HandGeometry = config.hand
        self.size = int(config.image.size)
        self.image_config: ImageConfig = dataclasses.replace(config.image, channels=self.channels)
        keep = None
        if objects is not None:
            keep = {str(o) for o in objects}
            known = {str(e.get("object")) for e in done_objects(manifest)}
            unknown = sorted(keep - known)
            if unknown:
                raise GpdInputError(f"{dataset_dir}: no object(s) {', '.join(unknown[:5])}"
                                    f"{' ...' if len(unknown) > 5 else ''} among its done objects")
        self.objects = None if keep is None else frozenset(keep)

        shards = []
        for entry in done_objects(manifest):
            obj = str(entry.get("object"))
            if keep is not None and obj not in keep:
                continue
            rel = entry.get("shard")
            if not isinstance(rel, str) or not rel:
                raise GpdInputError(f"{mpath}: object {obj!r} has no shard")
            path = os.path.join(dataset_dir, rel)
            if not os.path.isfile(path):
                raise GpdInputError(f"{path}: no such shard (listed in {mpath})")
            try:
                with h5py.File(path, "r") as f:
                    if int(f.attrs.get("complete", 0)) != 1:
                        raise GpdInputError(f"{path}: shard is incomplete")
                    ds = f["images"]
                    labels = f["labels"][()]
                    view = f["view"][()]
                    shape, chunks = ds.shape, ds.chunks
            except GpdInputError:
                raise
            except (OSError, KeyError, ValueError) as e:
                raise GpdInputError(f"{path}: not a readable gpd shard ({' '.join(str(e).split())[:120]})") from None
            m = int(labels.shape[0])
            if m == 0:
                continue
            c = len(stored_names)
            if len(shape) != 4 or shape[0] != m or shape[1] != c or shape[2] != self.size or shape[3] != self.size:
                raise GpdInputError(f"{path}: images of shape {tuple(shape)}, the manifest says "
                                    f"({m}, {c}, {self.size}, {self.size})")
            if view.shape != (m,):
                raise GpdInputError(f"{path}: {view.shape[0]} view indices for {m} labels")
            if not np.isin(labels, (0, 1)).all():
                raise GpdInputError(f"{path}: labels must be 0 or 1")
            mask = split_mask(manifest, obj, view, part, by)
            rows = np.flatnonzero(mask).astype(np.int64)
            shards.append(ShardPart(obj, path, rows, labels[rows].astype(np.int8), m,
                                    int(chunks[0]) if chunks else 0))
        self.shards: list[ShardPart] = shards

    def __len__(self) -> int:
        return int(sum(len(s.rows) for s in self.shards))

    def select(self, images: np.ndarray) -> np.ndarray:
        """The served channels of stored images (B, stored C, S, S) uint8: (B, C, S, S)."""
        if self.channel_index is None and not self.derived:
            return images
        if not self.derived:
            return images[:, self.channel_index]
        return select_channels(images, self.stored_channel_names, self.channel_names)

    @property
    def objects_in_order(self) -> np.ndarray:
        """(N,) str: the object of each exemplar, in the order of :attr:`labels`."""
        if not self.shards:
            return np.zeros(0, dtype=str)
        return np.repeat(np.array([s.object for s in self.shards]), [len(s.rows) for s in self.shards])

    @property
    def labels(self) -> np.ndarray:
        """(N,) int8: the labels in sequential order (shard by shard, rows ascending), the order
        :func:`iterate_batches` yields without a generator."""
        if not self.shards:
            return np.zeros(0, np.int8)
        return np.concatenate([s.labels for s in self.shards])

    @property
    def counts(self) -> dict:
        """``{"negative": n0, "positive": n1}``."""
        y = self.labels
        return {"negative": int(np.count_nonzero(y == 0)), "positive": int(np.count_nonzero(y == 1))}

    def fingerprint(self) -> dict:
        """What identifies the dataset in a training summary: its path and the manifest's
        ``code_version``, ``seed``, ``channels`` and total counts."""
        m = self.manifest
        out = {"path": os.path.abspath(self.dataset_dir), "code_version": m.get("code_version"),
               "seed": m.get("seed"), "channels": self.dataset_channels,
               "counts": dict(m.get("counts") or {})}
        if self.objects is not None:
            out["objects"] = sorted(self.objects)
        return out

    def __repr__(self) -> str:
        c = self.counts
        return (f"DatasetIndex({self.dataset_dir!r}, part={self.part!r}, by={self.by!r}, "
                f"channels={self.channels}: {len(self)} exemplars, {c['positive']} positive)")


def _words(layout) -> str:
    """``"15-channel"`` for a count-named layout, ``"approach3-layout"`` for the others."""
    return f"{layout}-channel" if isinstance(layout, int) else f"{layout}-layout"


def _blocks(index: DatasetIndex, chunk: int) -> list[tuple[int, int, int, np.ndarray | None]]:
    """(shard number, first row, end row, rows to keep relative to the first or None for all) of
    every ``chunk``-aligned block of rows holding at least one exemplar of the part."""
    out = []
    for si, sh in enumerate(index.shards):
        if len(sh.rows) == 0:
            continue
        block = sh.rows // chunk
        for rows in np.split(sh.rows, np.flatnonzero(np.diff(block)) + 1):
            start = int(rows[0] // chunk) * chunk
            stop = min(start + chunk, sh.num_rows)
            keep = None if len(rows) == stop - start else rows - start
            out.append((si, start, stop, keep))
    return out


class _Reader:
    """Open shard files for one pass; reads a block of rows, decompressing whole gzip chunks
    directly (zlib releases the GIL) when the chunk layout allows, else through h5py."""

    def __init__(self, index: DatasetIndex):
        self.index = index
        self.files: dict[int, object] = {}
        self.direct: dict[int, bool] = {}

    def _dataset(self, si: int):
        import h5py

        f = self.files.get(si)
        if f is None:
            path = self.index.shards[si].path
            try:
                f = h5py.File(path, "r")
            except OSError as e:
                raise GpdInputError(f"{path}: cannot open shard ({' '.join(str(e).split())[:120]})") from None
            self.files[si] = f
            ds = f["images"]
            self.direct[si] = (ds.chunks is not None and ds.compression == "gzip" and not ds.shuffle
                               and not ds.fletcher32 and ds.scaleoffset is None
                               and tuple(ds.chunks[1:]) == tuple(ds.shape[1:]))
        return f["images"]

    def read(self, si: int, start: int, stop: int) -> np.ndarray:
        ds = self._dataset(si)
        sh = self.index.shards[si]
        try:
            if self.direct[si] and start % sh.chunk_rows == 0:
                per = int(np.prod(ds.shape[1:]))
                parts = []
                for c0 in range(start, stop, sh.chunk_rows):  # the whole stored chunks, each inflated
                    mask, raw = ds.id.read_direct_chunk((c0, 0, 0, 0))
                    data = raw if mask & 1 else zlib.decompress(raw)  # bit 0 set: gzip was skipped
                    rows = min(sh.chunk_rows, stop - c0)
                    parts.append(np.frombuffer(data, np.uint8, count=rows * per).reshape((rows,) + ds.shape[1:]))
                return parts[0] if len(parts) == 1 else np.concatenate(parts)
            return ds[start:stop]
        except (OSError, ValueError, zlib.error) as e:
            raise GpdInputError(f"{sh.path}: cannot read rows {start}..{stop - 1} "
                                f"({' '.join(str(e).split())[:120]})") from None

    def close(self) -> None:
        for f in self.files.values():
            try:
                f.close()
            except Exception:  # pragma: no cover - closing a file h5py already closed
                pass
        self.files.clear()


def iterate_batches(index: DatasetIndex, batch_size: int, rng: np.random.Generator | None = None,
                    chunk: int = 64, buffer_chunks: int = 32) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """Yield ``(images, labels)``: uint8 (B, C, S, S) with the index's served channels and int64
    (B,), every exemplar of the part exactly once, in batches of ``batch_size`` (the last one
    smaller when the part does not divide evenly).

    The images are read in blocks of ``chunk`` rows aligned to multiples of ``chunk`` (use the
    shards' chunk size, 64, or a multiple of it: a block then costs whole chunks only).

    rng: None reads sequentially (shard by shard, rows ascending; deterministic). A Generator
    shuffles the order of the blocks across all shards, then the exemplars within a buffer of
    ``buffer_chunks`` blocks (at most ``buffer_chunks * chunk`` exemplars in memory, plus a
    batch carried over); the same generator state gives the same batches.

    The shard files stay open while the iterator runs and are closed when it ends or is closed.
    """
    for name, v in (("batch_size", batch_size), ("chunk", chunk), ("buffer_chunks", buffer_chunks)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
            raise GpdInputError(f"{name}: must be a positive integer, got {v!r}")
    blocks = _blocks(index, int(chunk))
    order = np.arange(len(blocks)) if rng is None else rng.permutation(len(blocks))
    reader = _Reader(index)
    try:
        shape = (index.num_channels, index.size, index.size)
        carry_x, carry_y = np.zeros((0,) + shape, np.uint8), np.zeros(0, np.int8)
        for g in range(0, len(blocks), buffer_chunks):
            group = [blocks[b] for b in order[g:g + buffer_chunks]]
            sizes = [stop - start if keep is None else len(keep) for _, start, stop, keep in group]
            n = len(carry_y) + sum(sizes)
            x = np.empty((n,) + shape, np.uint8)  # one buffer, filled in place
            y = np.empty(n, np.int8)
            x[:len(carry_y)], y[:len(carry_y)] = carry_x, carry_y
            at = len(carry_y)
            for (si, start, stop, keep), size in zip(group, sizes):
                block = reader.read(si, start, stop)
                if keep is not None:
                    block = block[keep]
                x[at:at + size] = index.select(block)
                sh = index.shards[si]
                y[at:at + size] = sh.labels[np.searchsorted(sh.rows, start):np.searchsorted(sh.rows, stop)]
                at += size
            last = g + buffer_chunks >= len(blocks)
            full = n if last else n - n % batch_size
            perm = None if rng is None else rng.permutation(n)
            for s in range(0, full, batch_size):
                if perm is None:
                    bx, by_ = x[s:s + batch_size], y[s:s + batch_size]
                else:
                    idx = np.sort(perm[s:min(s + batch_size, full)])  # sorted: faster gather, same batch
                    bx, by_ = x[idx], y[idx]
                yield bx, by_.astype(np.int64)
            rest = np.arange(full, n) if perm is None else perm[full:]
            carry_x, carry_y = x[rest], y[rest]
    finally:
        reader.close()


__all__ = ["DatasetIndex", "ShardPart", "iterate_batches", "PARTS", "SPLITS"]
