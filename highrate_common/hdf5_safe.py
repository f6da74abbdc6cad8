"""Objects of an HDF5 file reached without leaving the file.

An HDF5 file can make its reader open other files: an external link (``h5py.ExternalLink``)
opens the file it names when it is followed, a dataset with external raw storage
(``create_dataset(external=...)``) reads its samples from other files, and a virtual dataset
from its source files. A crafted recording can so turn a private key into "samples". h5py has
no setting that stops the library from following an external link (its link access list sets
a prefix and a count, not a refusal), so here no link is handed to the library to follow:

* a path is walked one link at a time from the root, each link's type read (H5Lget_info,
  which does not follow it) before anything is opened: a hard link is opened, a soft link's
  target path is walked the same way (within the file, at most `MAX_SOFT_LINKS` deep), an
  external or user-defined link is refused;
* a dataset's creation property list is read before any sample: external raw storage and a
  virtual layout are refused, and so is a filter the library cannot apply (said in one line
  here, rather than as whatever the read would fail with).
"""

from __future__ import annotations

import h5py
import numpy as np

from highrate_common.text import printable

#: Soft links followed in a row before the path is refused as a loop (HDF5's own limit).
MAX_SOFT_LINKS = 16


class Unreachable(Exception):
    """The object cannot be reached within the file; the message starts with a path in it."""


class Missing(Unreachable):
    """No object at the path (a link to a name that does not exist)."""


class _Loop(Exception):
    """More than `MAX_SOFT_LINKS` soft links in a row."""


def shown(text: str | bytes) -> str:
    """A name from the file for a one-line message: bytes decoded, control characters escaped
    (a crafted name must not start a line of its own)."""
    if isinstance(text, bytes):
        text = text.decode("utf-8", errors="replace")
    return printable(text)


def _parts(path: str) -> list[str]:
    return [part for part in path.split("/") if part not in ("", ".")]


def open_path(file: h5py.File, path: str) -> h5py.HLObject:
    """The object at the absolute ``path`` of ``file``, reached by hard and soft links within
    the file only; otherwise `Unreachable`, naming the link that leaves the file or is missing.
    """
    try:
        return _walk(h5py.h5g.open(file.id, b"/"), "", _parts(path), 0)
    except _Loop:
        raise Unreachable(f"{shown(path)} leads through more than {MAX_SOFT_LINKS} soft links "
                          "in a row (a loop?)") from None


def _walk(group: h5py.h5g.GroupID, base: str, parts: list[str],
          depth: int) -> h5py.HLObject:
    """Follow the names ``parts`` from ``group``, whose path is ``base``."""
    item: h5py.HLObject = h5py.Group(group)
    for i, name in enumerate(parts):
        if i:
            if not isinstance(item, h5py.Group):
                raise Missing(f"{shown(base)} is not a group")
            group = item.id
        base = f"{base}/{name}"
        item = _follow(group, name, base, depth)
    return item


def _follow(group: h5py.h5g.GroupID, name: str, path: str, depth: int) -> h5py.HLObject:
    """The object the link ``name`` of ``group`` (its path: ``path``) leads to, if it stays in
    the file."""
    links, key = group.links, name.encode("utf-8", errors="surrogateescape")
    if not links.exists(key):
        raise Missing(f"{shown(path)} is not in the file")
    kind = links.get_info(key).type
    if kind == h5py.h5l.TYPE_HARD:
        return _high_level(h5py.h5o.open(group, key))
    if kind == h5py.h5l.TYPE_SOFT:
        target = links.get_val(key).decode("utf-8", errors="surrogateescape")
        if depth >= MAX_SOFT_LINKS:
            raise _Loop
        absolute = target.startswith("/")
        start = h5py.h5g.open(group, b"/") if absolute else group
        base = "" if absolute else path.rsplit("/", 1)[0]
        try:
            return _walk(start, base, _parts(target), depth + 1)
        except Missing:
            raise Missing(f"{shown(path)} is a soft link to {shown(target)!r}, which is not in "
                          "the file") from None
        except Unreachable as exc:
            raise Unreachable(f"{shown(path)} is a soft link to {shown(target)!r}, and "
                              f"{exc}") from None
    if kind == h5py.h5l.TYPE_EXTERNAL:
        filename, inner = links.get_val(key)
        raise Unreachable(f"{shown(path)} is an external link to {shown(filename)}:"
                          f"{shown(inner)}, another file: highrate reads only the file it is "
                          "given")
    raise Unreachable(f"{shown(path)} is a user-defined link (type {kind}), which highrate does "
                      "not follow")


def _high_level(oid) -> h5py.HLObject:
    """h5py's object for a low-level identifier (a group, a dataset or a named datatype)."""
    kind = h5py.h5i.get_type(oid)
    if kind == h5py.h5i.GROUP:
        return h5py.Group(oid)
    if kind == h5py.h5i.DATASET:
        return h5py.Dataset(oid)
    return h5py.Datatype(oid)


#: Largest chunk (bytes, as stored uncompressed) a dataset may have. A chunk is inflated whole
#: for any sample read from it, once per block read: HDF5 allows chunks of up to 4 GiB, so a
#: file of a megabyte can hold one chunk of zeros that costs gigabytes and hours per block.
#: Writers chunk far smaller (h5py's automatic chunks at most 1 MiB, highrate's 0.5 MiB).
MAX_CHUNK_BYTES = 64 << 20


def storage_problem(dataset: h5py.Dataset, key: str) -> str | None:
    """Why the samples of ``dataset`` must not (or cannot) be read, or None: they live in other
    files (external raw storage, a virtual dataset), a filter is missing, or a chunk is larger
    than `MAX_CHUNK_BYTES`. Reads no sample."""
    chunks = dataset.chunks
    if chunks is not None:
        size = int(np.prod(chunks, dtype=np.float64)) * dataset.dtype.itemsize
        if size > MAX_CHUNK_BYTES:
            return (f"{key} is stored in chunks of {size / 2**20:.0f} MiB, beyond the "
                    f"{MAX_CHUNK_BYTES >> 20} MiB highrate reads (each is inflated whole for "
                    "every block read): write it with smaller chunks, e.g. h5py's chunks=True")
    plist = dataset.id.get_create_plist()
    if plist.get_layout() == h5py.h5d.VIRTUAL:
        count = plist.get_virtual_count()
        sources = ", ".join(
            f"{shown(plist.get_virtual_filename(i))}:{shown(plist.get_virtual_dsetname(i))}"
            for i in range(min(count, 3)))
        more = f" and {count - 3} more" if count > 3 else ""
        return (f"{key} is a virtual dataset, its samples mapped from {sources}{more}: "
                "highrate reads only samples stored in the file it is given")
    count = plist.get_external_count()
    if count:
        files = ", ".join(repr(shown(plist.get_external(i)[0])) for i in range(min(count, 3)))
        more = f" and {count - 3} more" if count > 3 else ""
        return (f"{key} keeps its samples in external files ({files}{more}): highrate reads "
                "only samples stored in the file it is given")
    for i in range(plist.get_nfilters()):
        # an optional filter too: a chunk skips it only where it failed on writing
        code, _, _, name = plist.get_filter(i)
        if not h5py.h5z.filter_avail(code):
            label = shown(name) or "unnamed"
            return (f"{key} cannot be read: its chunks are encoded by HDF5 filter {code} "
                    f"({label}), which this h5py does not have (a plugin such as the "
                    "hdf5plugin package provides it)")
    return None


def read_dataset(file: h5py.File, path: str) -> h5py.Dataset:
    """The dataset at ``path`` of ``file``, reached within the file (`open_path`) and with its
    samples stored in it (`storage_problem`); otherwise `Unreachable`, saying why. Reads no
    sample."""
    item = open_path(file, path)
    if not isinstance(item, h5py.Dataset):
        raise Missing(f"{shown(path)} is not a dataset")
    return stored_here(item, path)


def stored_here(dataset: h5py.Dataset, path: str) -> h5py.Dataset:
    """``dataset`` (at ``path``) if its samples are stored in its file (`storage_problem`),
    else `Unreachable`, saying why. Reads no sample."""
    problem = storage_problem(dataset, shown(path))
    if problem:
        raise Unreachable(problem)
    return dataset
