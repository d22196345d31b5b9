"""Reading a dataset from a stranger: its metadata is checked against the format first.

A dataset is data, never code, and its metadata says how much memory a read takes and
which objects it touches. So before any array is read, :func:`checked_store` wraps the Zarr
store in a :class:`CheckedStore` and reads every metadata document the format names (the
root, the shard groups of the manifest, each shard's arrays and levels), and each must
keep to the format:

- a document is at most :data:`MAX_DOC_BYTES` (read with a bounded range request) and is a
  Zarr v3 group or array, with no consolidated metadata and no storage transformers;
- an array has a data type the format allows (the exact one for a known name), at most
  :data:`MAX_NDIM` dimensions, a first dimension of at most :data:`MAX_ROWS`, a chunk (and
  a shard) of at most :data:`MAX_CHUNK_BYTES`, at most :data:`MAX_INNER_CHUNKS` chunks per
  shard, a regular chunk grid, a standard chunk key encoding and only the codecs in
  :data:`CODECS`; a known frame or level array has the format's per-frame shape and
  slot-sized shards;
- the root names its shards with plain names (:data:`NAME`), gives a slot size and an image
  size within bounds, and each shard's ``committed`` episodes fit its arrays;
- keys stay inside the store: no ``..``, absolute or backslash segment, and for a local
  directory no symbolic link or special file anywhere below the root (checked once at
  open: TensorStore reads the files directly, not through this wrapper).

Anything else is a :class:`~graspsrl.errors.DatasetError` in one line naming the object:
no huge allocation, no hang, no read outside the store. The wrapper then serves the
checked documents from memory (zarr-python reads each once) and, for arrays written with
per-chunk checksums (format 1.5: their codecs end in ``crc32c`` and every chunk is stored),
turns a missing chunk object into an error instead of silent fill values.
"""

from __future__ import annotations

import json
import math
import os
import re
import stat
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from zarr.abc.store import ByteRequest, RangeByteRequest
from zarr.core.buffer import Buffer, BufferPrototype, default_buffer_prototype
from zarr.storage import WrapperStore

from graspsrl.datasets import schema
from graspsrl.errors import DatasetError

MAX_DOC_BYTES = 1 << 20
"""Largest metadata document (``zarr.json``) read: 1 MiB (ours are a few KB)."""
MAX_ROWS = 1 << 24
"""Largest first dimension of an array: 16.7M frames per shard (the paper's whole dataset
is ~310k frames)."""
MAX_NDIM = 5
MAX_SIDE = 2048
"""Largest image side (height, width, level size) in pixels."""
MAX_SLOT = 4096
"""Largest slot (frames per episode + 1)."""
MAX_CHUNK_BYTES = 256 << 20
"""Largest decoded chunk, and largest shard, in bytes: 256 MiB."""
MAX_INNER_CHUNKS = 1 << 16
"""Most chunks in one Zarr shard (its index is allocated whole)."""
MAX_SHARDS = 4096
MAX_FILES = 1 << 22
"""Most entries below a local dataset root that the link scan visits."""
NAME = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.-]{0,63}$")
"""A shard group name (``w000``; merged datasets' ``m000``…)."""
DTYPES = {
    "bool": 1,
    "int8": 1,
    "uint8": 1,
    "int16": 2,
    "uint16": 2,
    "int32": 4,
    "uint32": 4,
    "float16": 2,
    "float32": 4,
    "int64": 8,
    "uint64": 8,
    "float64": 8,
}
"""Data types a dataset array may have, with their item sizes."""
CODECS = ("bytes", "blosc", "zstd", "gzip", "crc32c", "transpose", "sharding_indexed")
"""Codecs a dataset array may use (all of them decode data; none runs code)."""
_TABLE_DTYPES = {
    "length": "int32",
    "success": "bool",
    "target": "int32",
    "seed": "uint32",
    "checksum": "uint32",
    "objects": "int16",
}


def _fail(url: str, key: str, what: str) -> DatasetError:
    return DatasetError(f"{url} does not keep to the dataset format: {key}: {what}")


def check_key(url: str, key: str) -> None:
    """Refuse a store key that could leave the store (``..``, absolute, backslash, NUL)."""
    if (
        not key
        or key.startswith("/")
        or "\\" in key
        or "\x00" in key
        or any(part in ("", ".", "..") for part in key.split("/"))
    ):
        raise _fail(url, repr(key), "a key that leaves the store")


def scan_local(url: str, root: Path) -> None:
    """Refuse a local dataset with a symbolic link or a special file below ``root``."""
    seen = 0
    for top, dirs, files in os.walk(root, followlinks=False):
        for name in (*dirs, *files):
            seen += 1
            if seen > MAX_FILES:
                raise _fail(url, str(root), f"more than {MAX_FILES} entries")
            path = os.path.join(top, name)
            mode = os.lstat(path).st_mode
            if stat.S_ISLNK(mode):
                rel = os.path.relpath(path, root)
                raise _fail(url, rel, f"a symbolic link (to {os.readlink(path)!r})")
            if not (stat.S_ISDIR(mode) or stat.S_ISREG(mode)):
                raise _fail(url, os.path.relpath(path, root), "not a regular file")


def _int(value: Any, lo: int, hi: int) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and lo <= value <= hi


def _check_group(url: str, key: str, doc: dict[str, Any]) -> None:
    if doc.get("node_type") != "group":
        raise _fail(url, key, f"expected a group, found {doc.get('node_type')!r}")
    if doc.get("consolidated_metadata") not in (None, {}):
        raise _fail(url, key, "consolidated metadata is not part of the format")
    if not isinstance(doc.get("attributes", {}), dict):
        raise _fail(url, key, "attributes are not a JSON object")


def _codec_chain(url: str, key: str, codecs: Any, depth: int = 0) -> list[dict[str, Any]]:
    """The codecs of a chain (sharding's inner chains included), each checked."""
    if not isinstance(codecs, list) or not codecs or len(codecs) > 8 or depth > 1:
        raise _fail(url, key, "a malformed codec chain")
    out = []
    for codec in codecs:
        name = codec.get("name") if isinstance(codec, dict) else codec
        if name not in CODECS:
            raise _fail(url, key, f"unknown codec {name!r} (known: {', '.join(CODECS)})")
        out.append(codec if isinstance(codec, dict) else {"name": name})
    return out


def _check_array(url: str, key: str, doc: dict[str, Any], expect: dict[str, Any]) -> bool:
    """Check one array document; returns whether its chunks carry a crc32c (since 1.5)."""
    if doc.get("node_type") != "array":
        raise _fail(url, key, f"expected an array, found {doc.get('node_type')!r}")
    if doc.get("storage_transformers") not in (None, []):
        raise _fail(url, key, "storage transformers are not part of the format")
    dtype = doc.get("data_type")
    if not isinstance(dtype, str) or dtype not in DTYPES:
        raise _fail(url, key, f"data type {dtype!r} is not one the format allows")
    if expect.get("dtype") and dtype != expect["dtype"]:
        raise _fail(url, key, f"data type {dtype}, the format says {expect['dtype']}")
    shape = doc.get("shape")
    if not isinstance(shape, list) or not 1 <= len(shape) <= MAX_NDIM:
        raise _fail(url, key, f"shape {shape!r} is not 1 to {MAX_NDIM} dimensions")
    if not all(_int(n, 0, MAX_ROWS) for n in shape):
        raise _fail(url, key, f"shape {shape} is beyond the format's bounds ({MAX_ROWS})")
    if "tail" in expect and tuple(shape[1:]) != expect["tail"]:
        raise _fail(url, key, f"shape {shape}, the format says (N, {expect['tail']})")
    outer = _check_grid(url, key, doc, shape, DTYPES[dtype])
    inner, crc = _check_codecs(url, key, doc, outer)
    slot = expect.get("slot")
    if slot is not None and outer[0] != slot and inner is not None:
        raise _fail(url, key, f"shards of {outer[0]} frames, the slot is {slot}")
    return crc


def _check_grid(url: str, key: str, doc: dict[str, Any], shape: list[int], item: int) -> list:
    """The regular chunk grid's chunk shape, bounded; the chunk key encoding."""
    grid = doc.get("chunk_grid")
    conf = grid.get("configuration", {}) if isinstance(grid, dict) else {}
    outer = conf.get("chunk_shape") if isinstance(conf, dict) else None
    if not (isinstance(grid, dict) and grid.get("name") == "regular" and isinstance(outer, list)):
        raise _fail(url, key, "not a regular chunk grid")
    if len(outer) != len(shape) or not all(_int(c, 1, MAX_ROWS) for c in outer):
        raise _fail(url, key, f"chunk shape {outer} does not fit shape {shape}")
    if math.prod(outer) * item > MAX_CHUNK_BYTES:
        raise _fail(url, key, f"chunks of {outer} exceed {MAX_CHUNK_BYTES >> 20} MiB")
    enc = doc.get("chunk_key_encoding")
    econf = enc.get("configuration", {}) if isinstance(enc, dict) else None
    if not (
        isinstance(enc, dict)
        and enc.get("name") in ("default", "v2")
        and isinstance(econf, dict)
        and econf.get("separator", "/") in ("/", ".")
    ):
        raise _fail(url, key, "a chunk key encoding outside the format")
    return outer


def _check_codecs(
    url: str, key: str, doc: dict[str, Any], outer: list[int]
) -> tuple[list[int] | None, bool]:
    """(inner chunk shape of a sharded array or None, whether chunks end in crc32c)."""
    codecs = _codec_chain(url, key, doc.get("codecs"))
    inner: list[int] | None = None
    crc = codecs[-1]["name"] == "crc32c"
    for codec in codecs:
        if codec["name"] != "sharding_indexed":
            continue
        sconf = codec.get("configuration", {})
        inner = sconf.get("chunk_shape") if isinstance(sconf, dict) else None
        if not (isinstance(inner, list) and len(inner) == len(outer)):
            raise _fail(url, key, "a sharding codec without a matching chunk shape")
        if not all(_int(c, 1, o) and o % c == 0 for c, o in zip(inner, outer, strict=True)):
            raise _fail(url, key, f"inner chunks {inner} do not tile shards of {outer}")
        if math.prod(o // c for c, o in zip(inner, outer, strict=True)) > MAX_INNER_CHUNKS:
            raise _fail(url, key, f"more than {MAX_INNER_CHUNKS} chunks per shard")
        chain = _codec_chain(url, key, sconf.get("codecs"), depth=1)
        _codec_chain(url, key, sconf.get("index_codecs"), depth=1)
        if any(c["name"] == "sharding_indexed" for c in chain):
            raise _fail(url, key, "nested sharding is not part of the format")
        crc = chain[-1]["name"] == "crc32c"
    return inner, crc


def array_expectations(meta: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """What the format says of each known array of a shard group (name -> dtype/tail/slot)."""
    from graspsrl.datasets.disentangle import LEVEL_CHANNELS

    world = (meta.get("config") or {}).get("world") or {}
    h, w = world.get("height", 0), world.get("width", 0)
    slot = meta.get("slot_frames")
    out: dict[str, dict[str, Any]] = {}
    if _int(h, 1, MAX_SIDE) and _int(w, 1, MAX_SIDE):
        for name, (dtype, tail, _dims) in schema.frame_layout(h, w).items():
            out[name] = {"dtype": dtype, "tail": tail, "slot": slot}
    else:
        for name in schema.ALL_FRAME_ARRAYS:
            out[name] = {}
    for name, dtype in _TABLE_DTYPES.items():
        out[f"episodes/{name}"] = {"dtype": dtype}
    for level, channels in LEVEL_CHANNELS.items():
        out[f"levels/{level}"] = {"dtype": "uint8", "channels": channels, "slot": slot}
    return out


def check_root_meta(url: str, meta: Any) -> None:
    """The root's graspsrl attrs: a plain shard manifest, slot and image sizes in bounds."""
    if not isinstance(meta, dict):
        raise DatasetError(f"{url} is not a graspsrl dataset (no graspsrl attrs)")
    names = meta.get(schema.MANIFEST)
    if names is not None:
        if not isinstance(names, list) or len(names) > MAX_SHARDS:
            raise _fail(url, "zarr.json", "the shard manifest is not a list of names")
        for name in names:
            if not isinstance(name, str) or not NAME.match(name) or ".." in name:
                raise _fail(url, "zarr.json", f"shard name {name!r} is not a plain name")
    if "slot_frames" in meta and not _int(meta["slot_frames"], 2, MAX_SLOT):
        raise _fail(url, "zarr.json", f"slot_frames {meta['slot_frames']!r} outside 2..{MAX_SLOT}")
    world = (meta.get("config") or {}).get("world") if isinstance(meta.get("config"), dict) else {}
    for side in ("height", "width"):
        value = (world or {}).get(side)
        if value is not None and not _int(value, 1, MAX_SIDE):
            raise _fail(url, "zarr.json", f"image {side} {value!r} outside 1..{MAX_SIDE}")


class CheckedStore(WrapperStore[Any]):
    """A read-only Zarr store that keeps the reads of a stranger's dataset to the format.

    Use :func:`checked_store`; ``docs`` are the checked metadata documents (key -> bytes),
    ``checksummed`` the array paths whose every chunk must exist (format 1.5).
    """

    def __init__(self, store: Any, url: str) -> None:
        super().__init__(store)
        self.url = url
        self.docs: dict[str, bytes | None] = {}
        self.checksummed: set[str] = set()

    def _with_store(self, store: Any) -> CheckedStore:
        out = CheckedStore(store, self.url)
        out.docs, out.checksummed = self.docs, self.checksummed
        return out

    async def get(
        self,
        key: str,
        prototype: BufferPrototype | None = None,
        byte_range: ByteRequest | None = None,
    ) -> Buffer | None:
        check_key(self.url, key)
        prototype = prototype or default_buffer_prototype()
        if key.endswith("zarr.json") and byte_range is None:
            if key not in self.docs:  # a document the open-time check did not name
                self.docs[key] = await self._read_doc(key)
                self._check_any(key)
            data = self.docs[key]
            return None if data is None else prototype.buffer.from_bytes(data)
        got = await self._store.get(key, prototype, byte_range)
        if got is None:
            self._missing(key)
        return got

    async def get_partial_values(
        self,
        prototype: BufferPrototype,
        key_ranges: Iterable[tuple[str, ByteRequest | None]],
    ) -> list[Buffer | None]:
        pairs = list(key_ranges)
        for key, _ in pairs:
            check_key(self.url, key)
        got = await self._store.get_partial_values(prototype, pairs)
        for (key, _), value in zip(pairs, got, strict=True):
            if value is None:
                self._missing(key)
        return got

    def _missing(self, key: str) -> None:
        """A chunk object that a checksummed (1.5) array must have is gone: damage."""
        array, _, rest = key.rpartition("/c/")
        if not rest:  # v2-style or "." separator keys: ".../c.0.0" or ".../0.0"
            array = key.rpartition("/")[0]
        if array in self.checksummed:
            raise DatasetError(f"{self.url}: chunk object {key} is missing")

    async def _read_doc(self, key: str) -> bytes | None:
        if not self._store._is_open:
            await self._store._open()
        proto = default_buffer_prototype()
        got = await self._store.get(key, proto, RangeByteRequest(0, MAX_DOC_BYTES + 1))
        if got is None:
            return None
        data = got.to_bytes()
        if len(data) > MAX_DOC_BYTES:
            raise _fail(self.url, key, f"a metadata document over {MAX_DOC_BYTES >> 10} KiB")
        return data

    def _check_any(self, key: str) -> None:
        """The format's generic rules for a document found later (an array of a newer minor)."""
        doc = self.doc(key)
        if doc is None:
            return
        if doc.get("node_type") == "array":
            if _check_array(self.url, key, doc, {}):
                self.checksummed.add(key.rpartition("/")[0])
        else:
            _check_group(self.url, key, doc)

    def prefetch(self, keys: Iterable[str]) -> None:
        """Read the metadata documents ``keys`` concurrently (one round trip on a remote
        store instead of one per document)."""
        import asyncio

        from zarr.core.sync import sync

        todo = [k for k in dict.fromkeys(keys) if k not in self.docs]
        for key in todo:
            check_key(self.url, key)

        async def read_all() -> list[bytes | None]:
            return await asyncio.gather(*(self._read_doc(k) for k in todo))

        if todo:
            self.docs.update(zip(todo, sync(read_all()), strict=True))

    def doc(self, key: str) -> dict[str, Any] | None:
        """The parsed metadata document ``key`` (read and kept), None when absent."""
        from zarr.core.sync import sync

        check_key(self.url, key)
        if key not in self.docs:
            self.docs[key] = sync(self._read_doc(key))
        data = self.docs[key]
        if data is None:
            return None
        try:
            value = json.loads(data)
        except (ValueError, RecursionError):
            raise _fail(self.url, key, "not JSON") from None
        if not isinstance(value, dict) or value.get("zarr_format") != 3:
            raise _fail(self.url, key, "not a Zarr v3 document")
        return value


def checked_store(store: Any, url: str, local: Path | None = None) -> CheckedStore:
    """Wrap ``store`` and check the dataset's metadata against the format (see module doc).

    ``local`` is the root directory of a local dataset (scanned for links).
    """
    if local is not None:
        scan_local(url, local)
    checked = CheckedStore(store, url)
    root = checked.doc("zarr.json")
    if root is None:
        return checked  # the caller says "not a dataset"
    _check_group(url, "zarr.json", root)
    meta = (root.get("attributes") or {}).get(schema.META_KEY)
    if meta is None:
        return checked
    check_root_meta(url, meta)
    shards_doc = checked.doc(f"{schema.SHARDS}/zarr.json")
    if shards_doc is not None:
        _check_group(url, f"{schema.SHARDS}/zarr.json", shards_doc)
    names = meta.get(schema.MANIFEST)
    if not isinstance(names, list):  # before 1.2: the shard groups are listed
        names = _listed_shards(checked, url)
    nodes = ["", "episodes/", "levels/", "truth/", *(f"{a}/" for a in array_expectations(meta))]
    checked.prefetch(f"{schema.SHARDS}/{n}/{node}zarr.json" for n in names for node in nodes)
    for name in names:
        _check_shard(checked, url, str(name), meta)
    return checked


def _listed_shards(checked: CheckedStore, url: str) -> list[str]:
    """The shard group names found by listing ``shards/`` (datasets without a manifest)."""
    from zarr.core.sync import sync

    if not checked._store.supports_listing:
        return []

    async def listing() -> list[str]:
        return [k async for k in checked._store.list_dir(f"{schema.SHARDS}/")]

    try:
        names = sync(listing())
    except Exception:  # noqa: BLE001 - unlistable (HTTP): the reader says so itself
        return []
    names = [n.rstrip("/") for n in names]
    return sorted(n for n in names if NAME.match(n) and n != "zarr.json")[:MAX_SHARDS]


def _check_shard(checked: CheckedStore, url: str, name: str, meta: dict[str, Any]) -> None:
    base = f"{schema.SHARDS}/{name}"
    doc = checked.doc(f"{base}/zarr.json")
    if doc is None:
        return  # named, never created
    _check_group(url, f"{base}/zarr.json", doc)
    info = (doc.get("attributes") or {}).get(schema.SHARD_KEY)
    if info is None:
        return
    if not isinstance(info, dict) or not _int(info.get("committed"), 0, MAX_ROWS):
        raise _fail(url, f"{base}/zarr.json", "a shard record without a committed count")
    committed = int(info["committed"])
    slot = meta.get("slot_frames")
    if info.get("slot_frames") != slot:
        raise _fail(url, f"{base}/zarr.json", f"slot_frames {info.get('slot_frames')!r} ≠ {slot}")
    for group in ("episodes", "levels", "truth"):
        sub = checked.doc(f"{base}/{group}/zarr.json")
        if sub is not None:
            _check_group(url, f"{base}/{group}/zarr.json", sub)
    _check_shard_arrays(checked, url, base, meta, committed)


def _check_shard_arrays(
    checked: CheckedStore, url: str, base: str, meta: dict[str, Any], committed: int
) -> None:
    slot = meta.get("slot_frames")
    for array, expect in array_expectations(meta).items():
        key = f"{base}/{array}/zarr.json"
        adoc = checked.doc(key)
        if adoc is None:
            continue  # absent arrays are the reader's and validate's to name
        if "channels" in expect and isinstance(adoc.get("shape"), list) and adoc["shape"]:
            size = adoc["shape"][-1]
            expect = {**expect, "tail": (expect["channels"], size, size)}
            if not _int(size, 1, MAX_SIDE):
                raise _fail(url, key, f"level size {size!r} outside 1..{MAX_SIDE}")
        if _check_array(url, key, adoc, expect):
            checked.checksummed.add(f"{base}/{array}")
        rows = adoc["shape"][0]
        need = committed if array.startswith("episodes/") else committed * int(slot or 1)
        if rows < need and not array.startswith("levels/"):
            raise _fail(url, key, f"{rows} rows, fewer than the {need} committed")


def check_pack_members(url: str, infos: Iterable[Any]) -> None:
    """Refuse a pack (zip) with a member that could land outside its directory: an
    absolute name, a ``..`` or backslash segment, a drive letter, or a symbolic link."""
    for info in infos:
        name = info.filename
        mode = (info.external_attr >> 16) & 0o170000
        if stat.S_ISLNK(mode):
            raise _fail(url, repr(name), "a pack member that is a symbolic link")
        if (
            name.startswith("/")
            or "\\" in name
            or re.match(r"^[A-Za-z]:", name)
            or any(part == ".." for part in name.split("/"))
        ):
            raise _fail(url, repr(name), "a pack member whose name leaves the pack")
