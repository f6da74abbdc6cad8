"""HDF5 recordings that try to make highrate read other files: external raw storage, external
links, virtual datasets. Each is refused in one line naming the file and the object, before any
sample is read, and the other file is never opened (it is a FIFO here: opening it would block
until a writer comes, and the watcher that plays the writer counts every such open)."""

from __future__ import annotations

import os
import struct
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import h5py
import numpy as np
import pytest

from highrate.cli import main
from highrate.errors import UserError
from highrate.io.readers import open_time_series, read_time_series

SECRET = b"-----BEGIN OPENSSH PRIVATE KEY----- SECRET-KEY-0123456789abcdef -----END-----\n" * 4


def _recording(path: Path, build: Callable[[h5py.Group], None]) -> Path:
    """An HDF5 recording with one channel group, /channels/acceleration; ``build`` adds its
    'data' (a second, honest channel keeps the file otherwise valid)."""
    with h5py.File(path, "w") as f:
        group = f.create_group("channels/acceleration")
        group.attrs["fs"] = 100.0
        group.attrs["unit_str"] = "m/s^2"
        build(group)
        pin = f.create_group("channels/pin")
        pin.create_dataset("data", data=np.zeros(len(SECRET) // 8))
        pin.attrs["fs"] = 100.0
    return path


def _external_storage(target: str) -> Callable[[h5py.Group], None]:
    return lambda g: g.create_dataset("data", shape=(len(SECRET) // 8,), dtype="f8",
                                      external=[(target, 0, len(SECRET) // 8 * 8)])


def _external_link(target: str) -> Callable[[h5py.Group], None]:
    def build(g: h5py.Group) -> None:
        g["data"] = h5py.ExternalLink(target, "/x")
    return build


def _virtual(target: str) -> Callable[[h5py.Group], None]:
    def build(g: h5py.Group) -> None:
        layout = h5py.VirtualLayout(shape=(len(SECRET) // 8,), dtype="f8")
        layout[:] = h5py.VirtualSource(target, "x", shape=(len(SECRET) // 8,))
        g.create_virtual_dataset("data", layout, fillvalue=0.0)
    return build


def _virtual_unlimited(target: str) -> Callable[[h5py.Group], None]:
    """A virtual dataset whose extent follows its source's: finding it opens the source."""
    def build(g: h5py.Group) -> None:
        unlimited = h5py.h5s.UNLIMITED
        spaces = [h5py.h5s.create_simple((0,), (unlimited,)) for _ in range(3)]
        for space in spaces[:2]:
            space.select_hyperslab((0,), (unlimited,), (1,), (1,))
        plist = h5py.h5p.create(h5py.h5p.DATASET_CREATE)
        plist.set_virtual(spaces[0], target.encode(), b"x", spaces[1])
        h5py.h5d.create(g.id, b"data", h5py.h5t.NATIVE_DOUBLE, spaces[2], dcpl=plist)
    return build


HOSTILE = {
    "external_storage": (_external_storage, "keeps its samples in external files"),
    "external_link": (_external_link, "is an external link to"),
    "virtual": (_virtual, "is a virtual dataset, its samples mapped from"),
    "virtual_unlimited": (_virtual_unlimited, "is a virtual dataset, its samples mapped from"),
}


def _other_file(folder: Path) -> Path:
    """The file a hostile recording points at: an HDF5 file with the secret as samples, and the
    secret's bytes after it (external storage reads it as raw floats)."""
    path = folder / "other.h5"
    with h5py.File(path, "w") as f:
        f["x"] = np.frombuffer(SECRET[: len(SECRET) // 8 * 8], dtype="f8")
    return path


@pytest.mark.parametrize("case", sorted(HOSTILE))
@pytest.mark.parametrize("relative", [False, True])
def test_a_recording_pointing_at_another_file_is_refused_in_one_line(
        tmp_path, monkeypatch, capsys, case, relative) -> None:
    build, words = HOSTILE[case]
    monkeypatch.chdir(tmp_path)  # a relative name is looked for here too (external storage)
    secret = tmp_path / "id_rsa"
    secret.write_bytes(SECRET)
    other = _other_file(tmp_path)
    target = other if case != "external_storage" else secret
    path = _recording(tmp_path / "hostile.h5", build(target.name if relative else str(target)))
    with h5py.File(path, "r") as f:  # the file is what it claims: h5py itself follows it
        assert f["channels/acceleration/data"][:].tobytes() == SECRET[: len(SECRET) // 8 * 8]
    for read in (read_time_series, open_time_series):
        with pytest.raises(UserError) as caught:
            read(path)
        message = str(caught.value)
        assert message.startswith(f"{path}: /channels/acceleration/data {words} "), message
        assert "\n" not in message and b"SECRET" not in message.encode()
    assert main(["estimate", str(path), "--rig", "dropbear-ds8"]) == 2
    out = capsys.readouterr()
    lines = out.err.strip().splitlines()
    assert len(lines) == 1 and words in lines[0], out
    assert "SECRET" not in out.out + out.err


#: A process that opens a FIFO for writing whenever a reader waits on it, until a stop file is
#: there, then prints how many opens it saw (a process, not a thread: a reader blocked in C may
#: hold the interpreter's lock).
_WATCHER = """
import errno, os, sys, time
fifo, stop = sys.argv[1], sys.argv[2]
print("ready", flush=True)
opens = 0
while not os.path.exists(stop):
    try:
        fd = os.open(fifo, os.O_WRONLY | os.O_NONBLOCK)
    except OSError as exc:
        if exc.errno != errno.ENXIO:  # ENXIO: no reader has it open
            raise
        time.sleep(0.0005)
        continue
    opens += 1
    os.close(fd)
    time.sleep(0.001)
print(opens)
"""


def _opens_of(fifo: Path, action: Callable[[], object]) -> tuple[int, BaseException | None]:
    """How often ``fifo`` is opened for reading while ``action`` runs, and what it raised."""
    stop = fifo.with_name("stop")
    watcher = subprocess.Popen([sys.executable, "-c", _WATCHER, str(fifo), str(stop)],
                               stdout=subprocess.PIPE, text=True)
    assert watcher.stdout.readline() == "ready\n"
    raised = None
    try:
        action()
    except BaseException as exc:  # noqa: BLE001 - handed back to the test
        raised = exc
    finally:
        stop.touch()
        out = watcher.communicate(timeout=10)[0]
        stop.unlink()
    return int(out), raised


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs FIFOs")
@pytest.mark.parametrize("case", sorted(HOSTILE))
def test_the_other_file_is_never_opened(tmp_path, case) -> None:
    fifo = tmp_path / "target"
    os.mkfifo(fifo)
    build, words = HOSTILE[case]
    path = _recording(tmp_path / "hostile.h5", build(str(fifo)))
    opens, raised = _opens_of(fifo, lambda: read_time_series(path))
    assert opens == 0, f"{case}: the other file was opened ({opens} opens seen)"
    assert isinstance(raised, UserError) and words in str(raised), raised
    # the watcher does see an open for reading
    seen, _ = _opens_of(fifo, lambda: os.close(os.open(fifo, os.O_RDONLY)))
    assert seen >= 1


@pytest.mark.parametrize(("where", "key"), [("channels/acceleration", "/channels/acceleration"),
                                            ("channels", "/channels")])
def test_an_external_link_above_the_data_is_refused_too(tmp_path, where, key) -> None:
    other = _other_file(tmp_path)
    path = tmp_path / "above.h5"
    with h5py.File(path, "w") as f:
        if where == "channels":
            f["channels"] = h5py.ExternalLink(str(other), "/")
        else:
            f.create_group("channels")
            f["channels/acceleration"] = h5py.ExternalLink(str(other), "/")
    with pytest.raises(UserError, match=rf"^{path}: {key} is an external link to {other}:/, "
                                        r"another file: highrate reads only the file it is given$"):
        read_time_series(path)


def test_soft_links_within_the_file_are_followed_wherever_they_point(tmp_path) -> None:
    path = tmp_path / "soft.h5"
    values = np.linspace(0, 1, 50)
    with h5py.File(path, "w") as f:
        f["raw/run1/acceleration"] = values  # outside /channels
        g = f.create_group("channels/acceleration")
        g.attrs["fs"] = 100.0
        g["data"] = h5py.SoftLink("/raw/run1/acceleration")
        f["channels/pin"] = h5py.SoftLink("/pin_group")  # a whole channel group, elsewhere
        pin = f.create_group("pin_group")
        pin.attrs["fs"] = 100.0
        pin["data"] = h5py.SoftLink("../raw/run1/acceleration")  # relative: not in the file
    with pytest.raises(UserError, match=r"soft\.h5: /channels/pin/data is a soft link to "
                                        r"'\.\./raw/run1/acceleration', which is not in the file"):
        read_time_series(path)
    with h5py.File(path, "a") as f:
        del f["pin_group/data"]
        f["pin_group/data"] = h5py.SoftLink("/channels/acceleration/data")  # a chain of two
    series = read_time_series(path)
    for name in ("acceleration", "pin"):
        np.testing.assert_array_equal(series.channel(name), values)


def test_soft_links_that_loop_or_lead_out_of_the_file_are_refused(tmp_path) -> None:
    other = _other_file(tmp_path)
    path = tmp_path / "loop.h5"
    with h5py.File(path, "w") as f:
        g = f.create_group("channels/acceleration")
        g.attrs["fs"] = 100.0
        g["data"] = h5py.SoftLink("/a")
        f["a"] = h5py.SoftLink("/b")
        f["b"] = h5py.SoftLink("/a")
    with pytest.raises(UserError, match=r"^.*loop\.h5: /channels/acceleration/data leads "
                                        r"through more than 16 soft links in a row \(a loop\?\)$"):
        read_time_series(path)
    with h5py.File(path, "a") as f:
        del f["b"]
        f["b"] = h5py.ExternalLink(str(other), "/x")
    with pytest.raises(UserError, match=rf"loop\.h5: /channels/acceleration/data is a soft link "
                                        rf"to '/a', and /a is a soft link to '/b', and /b is an "
                                        rf"external link to {other}:/x, another file"):
        read_time_series(path)


def test_names_in_a_message_stay_on_one_line(tmp_path) -> None:
    path = tmp_path / "names.h5"
    with h5py.File(path, "w") as f:
        g = f.create_group("channels/acceleration")
        g.attrs["fs"] = 100.0
        g["data"] = h5py.ExternalLink("evil\nsecond line.h5", "/x\r\n")
    with pytest.raises(UserError) as caught:
        read_time_series(path)
    assert "\n" not in str(caught.value) and "evil\\nsecond line.h5:/x\\r\\n" in str(caught.value)


def test_a_filter_h5py_lacks_is_one_line_before_any_sample(tmp_path) -> None:
    path = tmp_path / "lzf.h5"
    with h5py.File(path, "w") as f:
        g = f.create_group("channels/acceleration")
        g.attrs["fs"] = 100.0
        g.create_dataset("data", data=np.arange(1000.0), chunks=(100,), compression="lzf")
    content = bytearray(path.read_bytes())
    at = content.find(b"lzf\x00") - 8  # the filter's id, 8 bytes before its name
    assert struct.unpack("<H", content[at : at + 2]) == (32000,) and not h5py.h5z.filter_avail(
        32123)
    content[at : at + 2] = struct.pack("<H", 32123)  # an id no library here registers
    path.write_bytes(bytes(content))
    with pytest.raises(UserError, match=r"^.*lzf\.h5: /channels/acceleration/data cannot be "
                                        r"read: its chunks are encoded by HDF5 filter 32123 "
                                        r"\(lzf\), which this h5py does not have"):
        open_time_series(path)


def test_a_chunk_larger_than_any_writer_makes_is_refused_before_it_is_inflated(tmp_path):
    """One gzip chunk of 128 MiB of zeros takes a few hundred kB on disk; reading a block from
    it inflates it whole, block after block: refused, naming the channel and a way out."""
    samples = 1 << 24

    def one_big_chunk(g: h5py.Group) -> None:
        g.create_dataset("data", shape=(samples,), dtype="f8", chunks=(samples,),
                         compression="gzip")
        g["data"][:8] = 1.0  # the one chunk is written: a file of a fraction of a MiB

    path = _recording(tmp_path / "bomb.h5", one_big_chunk)
    assert path.stat().st_size < (1 << 20)
    with pytest.raises(UserError, match=r"/channels/acceleration/data is stored in chunks of "
                                        r"128 MiB, beyond the 64 MiB highrate reads .*chunks=True"):
        read_time_series(path)
