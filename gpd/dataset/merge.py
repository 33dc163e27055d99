"""``gpd dataset merge``: several datasets as one, so that one ``gpd train`` run sees them all
(e.g. two batches of simulator labels, or the datasets of two mesh collections).

The merged directory holds a copy of every done object's shard (a hard link where the file
system allows) under the name ``<source>.<object>``, where ``<source>`` is the source
directory's base name; its manifest lists them with their counts, checksums and split. The
sources must agree on what an exemplar is: the same channel layout and channel names, the same
image settings and the same hand (the merged manifest's ``config`` is the first source's, and
each source's build record, seed and counts are kept under ``build.sources``). The object split
is the union of the sources' held-out objects (renamed); a view split needs the same
``val_views`` in every source. The merged directory is built beside ``out`` under a temporary
name and renamed at the end, so a failed merge leaves nothing at ``out``.
"""
from __future__ import annotations

import json
import os
import shutil
import tempfile

from ..errors import GpdInputError
from ..io.atomic import check_destination
from .manifest import FORMAT, VERSION, done_objects, manifest_path, read_manifest


def _exemplar_kind(manifest: dict) -> dict:
    """What an exemplar of this dataset is: its channels and the image and hand settings."""
    config = manifest.get("config") or {}
    return {"channels": manifest.get("channels"), "channel_names": manifest.get("channel_names"),
            "image": config.get("image"), "hand": config.get("hand")}


def merge_datasets(sources: list[str], out: str) -> dict:
    """Write the datasets ``sources`` (directories) as one dataset at ``out`` (module doc), which
    must not exist yet. Returns the merged manifest. GpdInputError, with nothing written, when a
    source is not a dataset, two sources share a base name, they disagree on the exemplar or the
    view split, or ``out`` exists."""
    from .build import code_version

    if len(sources) < 2:
        raise GpdInputError("dataset merge: give at least two datasets")
    if os.path.lexists(out):
        raise GpdInputError(f"{out}: already exists (the merge writes a new directory)")
    out = check_destination(out)  # its directory exists
    manifests = [read_manifest(s) for s in sources]
    prefixes = [os.path.basename(os.path.normpath(os.path.abspath(s))) for s in sources]
    for i, p in enumerate(prefixes):
        if p in prefixes[:i]:
            raise GpdInputError(f"{sources[i]}: has the same base name as another source ({p}); "
                                "merged objects are named after their source's base name")
    kind = _exemplar_kind(manifests[0])
    for s, m in zip(sources[1:], manifests[1:]):
        other = _exemplar_kind(m)
        bad = [k for k in kind if other[k] != kind[k]]
        if bad:
            raise GpdInputError(f"{s}: its exemplars differ from {sources[0]}'s ({', '.join(bad)} differ)")
    views = [sorted(m.get("split", {}).get("val_views", [])) for m in manifests]
    for s, v in zip(sources[1:], views[1:]):
        if v != views[0]:
            raise GpdInputError(f"{s}: its validation views {v} differ from {sources[0]}'s {views[0]}")

    tmp = tempfile.mkdtemp(prefix=".tmp-merge-", dir=os.path.dirname(os.path.abspath(out)))
    try:
        os.makedirs(os.path.join(tmp, "shards"))
        entries, val = [], []
        for src, m, prefix in zip(sources, manifests, prefixes):
            held = set(m.get("split", {}).get("val_objects", []))
            for e in done_objects(m):
                name = f"{prefix}.{e['object']}"
                path = os.path.join(src, e["shard"])
                if not os.path.isfile(path):
                    raise GpdInputError(f"{path}: missing (the manifest of {src} lists it)")
                shard = os.path.join("shards", name + os.path.splitext(path)[1])
                try:
                    os.link(path, os.path.join(tmp, shard))
                except OSError:
                    shutil.copyfile(path, os.path.join(tmp, shard))
                entries.append({**e, "object": name, "shard": shard, "source": os.path.abspath(src)})
                if e["object"] in held:
                    val.append(name)
        neg = sum(e["counts"]["negative"] for e in entries)
        pos = sum(e["counts"]["positive"] for e in entries)
        first = manifests[0]
        manifest = {"format": FORMAT, "version": VERSION, "code_version": code_version(),
                    "code_versions": [code_version()], "seed": first.get("seed"),
                    "config": first.get("config"), "channels": kind["channels"],
                    "channel_names": kind["channel_names"],
                    "build": {"kind": "merge", "sources": [
                        {"path": os.path.abspath(s), "build": m.get("build"), "seed": m.get("seed"),
                         "code_version": m.get("code_version"), "counts": m.get("counts")}
                        for s, m in zip(sources, manifests)]},
                    "objects": entries, "split": {"val_objects": val, "val_views": views[0]},
                    "counts": {"objects": len(entries), "skipped": 0, "exemplars": neg + pos,
                               "negative": neg, "positive": pos}}
        with open(manifest_path(tmp), "w") as fh:
            json.dump(manifest, fh, indent=1)
        os.rename(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return manifest


def add_merge_parser(dsub) -> None:
    m = dsub.add_parser("merge", help="write several datasets as one (objects renamed <source>.<object>) "
                                      "for one gpd train run")
    m.add_argument("out", metavar="OUT", help="merged dataset directory (must not exist)")
    m.add_argument("sources", metavar="DATASET", nargs="+", help="the datasets to merge (two or more)")
    m.set_defaults(func=cmd_dataset_merge)


def cmd_dataset_merge(args) -> int:
    manifest = merge_datasets(args.sources, args.out)
    c = manifest["counts"]
    print(f"{args.out}: {c['objects']} objects from {len(args.sources)} datasets, {c['exemplars']} exemplars "
          f"({c['positive']} positive, {c['negative']} negative), {len(manifest['split']['val_objects'])} "
          f"held out")
    return 0


__all__ = ["merge_datasets"]
