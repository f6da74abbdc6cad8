"""Recordings for the differential test of the readers: what each reads to, or the one line it
fails with, is kept in ``reader_oracle.json`` and every reader must give exactly that.

The cases are the edge cases of test_readers.py (line ends, header variants, blank cells,
Unicode spaces, VT/FF, shifted rows, gzip, UTF-16, byte-order marks) and a seeded mutation fuzz
of small DROPBEAR and CSV files (tokens inserted, spans deleted, lines doubled), plus a few HDF5
files. Every file is a few kB: the differential test reads them all in about a second.

The oracle is a frozen whole-file reading of each case (a file's bytes read whole, then
parsed, by the readers of commit de5edac); the block readers must read every case alike. ``python -m
tests.highrate.reader_cases`` writes it from whichever ``highrate`` is imported first: with that
commit's tree first on ``PYTHONPATH`` (``git archive de5edac highrate highrate_common | tar -x``,
run from outside the checkout) for new cases.
"""

from __future__ import annotations

import gzip
import hashlib
import json
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

ORACLE = Path(__file__).with_name("reader_oracle.json")

_HEADER = (
    "C:\\Users\\PXIe\\Desktop\\trial data\\test0.txt\n"
    "Programmer - None\n"
    "Striker Velocity - 0.00179\n"
    "Sampling Frequency - {fs}\n"
    "Tue, Jul 19, 2022 10:55 PM\n"
    "Low G Accel\tAccel\tPinLoc\tTime\n"
    "Voltage (unscaled)\tVoltage (unscaled)\tVoltage (unscaled)\tSec\n"
    "0.0 0.0 0\t\t0.0 0.0 0\t\n"
    "\n"
)


def dropbear_text(n: int = 30, fs: float = 5000.0, t_start: int = 0) -> str:
    """A DROPBEAR file of ``n`` rows as LabVIEW prints them (``%.5E``, tab-separated)."""
    t = (t_start + np.arange(n)) / fs
    a = np.sin(2 * np.pi * 26.0 * t)
    rows = "".join(
        f"{a[i]:.5E}\t{0.5 * a[i]:.5E}\t{1.2 + 0.001 * i:.5E}\t{t[i]:.5E}\n" for i in range(n)
    )
    return _HEADER.format(fs=f"{fs:g}") + rows


def csv_text(n: int = 30, fs: float = 1000.0, time: bool = True) -> str:
    """A CSV file of ``n`` rows, with a time column or without."""
    head = "time [s],acceleration [m/s^2],pin [V]\n" if time else "acceleration,pin\n"
    rows = []
    for i in range(n):
        values = [f"{np.sin(0.3 * i):.6f}", f"{1.5 + 0.01 * i:.4f}"]
        rows.append(",".join(([repr(i / fs)] if time else []) + values) + "\n")
    return head + "".join(rows)


def edge_cases() -> dict[str, tuple[bytes, float | None]]:
    """The hand-made edge cases: file name -> (content, fs_hz given by the caller)."""
    d, c = dropbear_text(), csv_text()
    lines = d.splitlines()
    cases: dict[str, tuple[bytes, float | None]] = {
        "plain.txt": (d.encode(), None),
        "crlf.txt": (d.replace("\n", "\r\n").encode(), None),
        "cr.txt": (d.replace("\n", "\r").encode(), None),
        "plain.csv": (c.encode(), None),
        "crlf.csv": (c.replace("\n", "\r\n").encode(), None),
        "cr.csv": (c.replace("\n", "\r").encode(), None),
        "notime.csv": (csv_text(time=False).encode(), 250.0),
        "bom.csv": (b"\xef\xbb\xbf" + c.encode(), None),
        "bom.txt": (b"\xef\xbb\xbf" + d.encode(), None),
        "utf16.csv": (c.encode("utf-16"), None),
        "utf16be.csv": (b"\xfe\xff" + c.encode("utf-16-be"), None),
        "utf16_odd.csv": (c.encode("utf-16")[:-1], None),
        "gz.txt": (gzip.compress(d.encode(), mtime=0), None),
        "gz.csv": (gzip.compress(c.encode(), mtime=0), None),
        "gz_cut.txt": (gzip.compress(d.encode(), mtime=0)[:-30], None),
        "gz_utf16.csv": (gzip.compress(c.encode("utf-16"), mtime=0), None),
        "late.txt": (dropbear_text(n=10, t_start=69990).encode(), None),
        "rate_given.txt": (d.encode(), 4000.0),
        "short8.txt": ("\n".join(lines[:8] + lines[9:]).encode() + b"\n", None),
        "short7.txt": ("\n".join(lines[:7] + lines[9:]).encode() + b"\n", None),
        "tabbed7.txt": ("\n".join(lines[:7] + [r + "\t" for r in lines[9:]]) + "\n", None),
        "numeric8.txt": ("\n".join(lines[:7] + ["0\t0\t0\t0"] + lines[8:]) + "\n", None),
        "blank10.txt": ("\n".join(lines[:9] + [""] + lines[9:]) + "\n", None),
        "extra_top.txt": (("exported by a logger\n" + d).encode(), None),
        "cr_head_lf_data.txt": (b"C:\\x\rP\rS\rSampling Frequency - 1000\rdate\rTime\ta\rSec\t"
                                b"Voltage\rx\ry\r0\t1\n0.001\t2\n", None),
        "nbsp_tail.txt": (b"C:\\x\nP\nS\nSampling Frequency - 1000\nd\nTime\ta\nSec\tV\nx\ny\n"
                          b"0\t1\n0.001\t2\n\xc2\x85", None),
        "cr_head.csv": (b"time,a\r0,1\n0.001,2\n", None),
        "cr_all_lf_end.csv": (b"time,a\r0,1\r0.001,2\n", None),
        "nbsp_end.csv": (b"time,a\n0,1\n0.001,2\n\xc2\xa0", None),
        "unicode_tail.csv": (b"time,a\n0,1\n0.001,2\n\x1c\xe2\x80\xa8 \n", None),
        "long_tail.csv": (b"a,b\n1,2\n3,4\n" + ("\u00a0" * 300 + " ").encode(), 10.0),
        "ls_tail.csv": (b"a,b\n1,2\n3,4\n" + ("\u2028" * 100).encode(), 10.0),
        "blank_cells.csv": (b"time,acceleration,pinloc\r\n0,1,\r\n0.001,2,5\r\n0.002,3,6\r\n",
                            None),
        "space_cells.csv": (b"time,acceleration,pinloc\n0,1, \n0.001,\t,5\n0.002,3,6\n", None),
        "gaps.csv": (b"time,a,b\n0.000,1.5,2\n0.001,,3\n0.002,nan,NaN\n0.003, NAN ,4\n"
                     b"0.004,5,\n", None),
        "ff.csv": (b"a,b\n1,\x0c\n2,3\n", 100.0),
        "vt.csv": (b"c0,c1\n4,4\r\n\x0b,1\r\n4,4\r\n", 100.0),
        "lone_cr.csv": (b"c0,c1,c2\n1,\r,1\n4,4,4\n", 100.0),
        "nan_payload.csv": (b"time,a\n0,1\n0.0002,nan(1)\n0.0004,3\n", 5000.0),
        "extra_cell.csv": (b"time,a\n0,1\n0.0002,2\n0.0004,3,\n", 5000.0),
        "shifted.csv": (b"a,b\n1,10\n2,20,99\n3\n4,40\n", 5000.0),
        "units_row.csv": (b"time,acceleration\ns,m/s^2\n0,1\n0.001,2\n", None),
        "licence.csv": (b"MIT License\n\nCopyright (c) someone\n", None),
        "semicolons.csv": (b"time;a\n0;1\n0.001;2\n", None),
        "one_row.csv": (b"time,a\n0,1\n", None),
        "decreasing.csv": (b"time,a\n0.002,1\n0.001,2\n0,3\n", None),
        "jitter.csv": ("time,a\n" + "".join(f"{t!r},0\n" for t in
                                            [0, 0.001, 0.002, 0.003, 0.004, 0.005, 0.0064,
                                             0.007]), None),
        "empty.csv": (b"", None),
        "header_only.csv": (b"time,a\n", None),
        "header_only.txt": (_HEADER.format(fs="5000").encode(), None),
        "trailing_blank_lines.txt": ((d + "\n\n  \n\t\n").encode(), None),
        "blank_inside.txt": ("\n".join(lines[:20] + [""] + lines[20:]).encode(), None),
        "inf.txt": ("\n".join(lines[:14] + ["1.0\tinf\t1.0\t" + lines[14].split("\t")[3]]
                              + lines[15:]).encode(), None),
        "vt_dropbear.txt": ("\n".join(lines[:14] + [lines[14].replace("\t", "\x0b", 1)]
                                      + lines[15:]).encode(), None),
        "underscore.txt": ("\n".join(lines[:14] + ["1_0\t2\t3\t" + lines[14].split("\t")[3]]
                                     + lines[15:]).encode(), None),
        "cut_last.txt": (d[: d.rstrip().rfind("\t")].encode(), None),
        "rate_text.txt": (d.replace("Sampling Frequency - 5000", "Sampling Frequency - fast")
                          .encode(), None),
        "rate_slow.txt": (d.replace("Sampling Frequency - 5000", "Sampling Frequency - 2500")
                          .encode(), None),
        "rate_huge.txt": (d.replace("Sampling Frequency - 5000", "Sampling Frequency - 1e12")
                          .encode(), None),
        "binary.csv": (bytes(range(256)) * 4, None),
        "lf_head_cr_body.txt": ("\n".join(lines[:9]) + "\n" + "\r".join(lines[9:]), None),
        "lf_head_cr_body.csv": (c.split("\n", 1)[0] + "\n" + c.split("\n", 1)[1]
                                .replace("\n", "\r"), None),
        "lone_cr_in_row.txt": ("\n".join(lines[:14] + [lines[14].replace("\t", "\t\r", 1)]
                                         + lines[15:]), None),
        "ff_row_start.txt": ("\n".join(lines[:14] + ["\x0c" + lines[14]] + lines[15:]), None),
        "nbsp_then_lone_cr.txt": ("\n".join(lines[:12] + ["\u00a0" + lines[12]] + lines[13:20]
                                            + [lines[20].replace("\t", "\t\r", 1)]
                                            + lines[21:]), None),
        "lone_cr_then_bad.txt": ("\n".join(lines[:12] + [lines[12].replace("\t", "\t\r", 1)]
                                           + lines[13:30] + ["1\t2"] + lines[30:]), None),
        "blank_lines_inside.txt": ("\n".join(lines[:20] + [""] * 5 + lines[20:]), None),
        "spaces_inside.csv": (c.replace("\n", "\n   \t\n", 1), None),
        "crlf_trailing_ws.txt": ((d + "\n  \n\t\n").replace("\n", "\r\n"), None),
    }
    return {name: (content.encode() if isinstance(content, str) else content, fs)
            for name, (content, fs) in cases.items()}


_TOKENS = (b"\r", b"\n", b"\r\n", b" ", b"\t", b",", b"nan", b"NaN", b"inf", b"-", b"E", b"e+",
           b"1", b"0.5", b"\x0b", b"\x0c", b"\xc2\xa0", b"\xe2\x80\xa8", b"\x1c", b"(", b"abc",
           b"\xff", b"1_0", b"\n\n", b"  \n")
#: Tokens that leave most files readable: white space, line ends, a doubled separator.
_GENTLE_TOKENS = (b" ", b"\t", b"\r", b"\r\n", b"\n", b"  \t", b"\xc2\xa0", b"\x0b", b"\x0c",
                  b"\x1c", b"\xe2\x80\xa8", b"\xc2\x85")


def _mutate(base: bytes, rng: np.random.Generator, tokens: tuple[bytes, ...] = _TOKENS,
            kinds: int = 3) -> bytes:
    """One to three random edits of ``base``: a token inserted, a span deleted, a line doubled
    (the first ``kinds`` of these)."""
    data = bytearray(base)
    for _ in range(int(rng.integers(1, 4))):
        kind = int(rng.integers(0, kinds))
        where = int(rng.integers(0, len(data) + 1))
        if tokens is _GENTLE_TOKENS:  # next to a separator or a line end, not inside a number
            cuts = [i for i, b in enumerate(data) if b in b"\t,\n"]
            where = cuts[int(rng.integers(0, len(cuts)))] + int(rng.integers(0, 2))
        if kind == 0:
            data[where:where] = tokens[int(rng.integers(0, len(tokens)))]
        elif kind == 1:
            del data[where : where + int(rng.integers(1, 6))]
        else:
            start = data.rfind(b"\n", 0, where) + 1
            stop = data.find(b"\n", where)
            stop = len(data) if stop == -1 else stop + 1
            data[stop:stop] = data[start:stop]
    return bytes(data)


def fuzz_cases(count: int = 240, seed: int = 2024) -> dict[str, tuple[bytes, float | None]]:
    """Seeded mutations of small DROPBEAR and CSV files: every other one by white space and line
    ends only; a third of them gzip-compressed."""
    rng = np.random.default_rng(seed)
    bases = [
        (dropbear_text(n=12).encode(), None, "txt"),
        (dropbear_text(n=12).replace("\n", "\r\n").encode(), None, "txt"),
        (csv_text(n=12).encode(), None, "csv"),
        (csv_text(n=12, time=False).encode(), 100.0, "csv"),
    ]
    cases = {}
    for k in range(count):
        base, fs, ext = bases[k % len(bases)]
        gentle = k % 2 == 1  # white space only: most of these still read
        content = _mutate(base, rng, _GENTLE_TOKENS, 1) if gentle else _mutate(base, rng)
        if k % 3 == 2:
            content = gzip.compress(content, mtime=0)
        cases[f"fuzz{k:03d}.{ext}"] = (content, fs)
    return cases


def hdf5_cases(folder: Path) -> dict[str, float | None]:
    """A few HDF5 files written into ``folder``: file name -> fs_hz given by the caller."""
    import h5py

    def write(name: str, build: Callable[[h5py.File], None]) -> None:
        with h5py.File(folder / name, "w") as f:
            build(f)

    def channels(f: h5py.File, data: dict[str, np.ndarray], fs=25600.0, unit="m/s^2") -> None:
        for key, values in data.items():
            g = f.create_group(f"channels/{key}")
            g.create_dataset("data", data=values)
            if fs is not None:
                g.attrs["fs"] = fs
            g.attrs["unit_str"] = unit

    rng = np.random.default_rng(7)
    noise = rng.standard_normal(1000)
    with_nan = noise.copy()
    with_nan[[3, 500, 999]] = np.nan
    with_inf = noise.copy()
    with_inf[700] = -np.inf
    write("two.h5", lambda f: channels(f, {"acceleration": noise, "pin": 1.2 + 0.1 * noise}))
    write("int16.h5", lambda f: channels(f, {"acceleration": (noise * 1000).astype(np.int16)}))
    write("float32.h5", lambda f: channels(f, {"acceleration": noise.astype(np.float32)}))
    write("float16.h5", lambda f: channels(f, {"acceleration": noise.astype(np.float16)}))
    write("nan.h5", lambda f: channels(f, {"acceleration": with_nan}))
    write("inf.h5", lambda f: channels(f, {"acceleration": with_inf}))
    write("nofs.h5", lambda f: channels(f, {"acceleration": noise}, fs=None))
    write("bytes_unit.h5", lambda f: channels(f, {"acceleration": noise}, unit=np.bytes_(b"g")))
    write("lengths.h5", lambda f: channels(f, {"a": noise, "b": noise[:999]}))
    write("chunked.h5", lambda f: f.create_group("channels/acceleration").create_dataset(
        "data", data=noise, chunks=(64,), compression="gzip", shuffle=True))
    with h5py.File(folder / "chunked.h5", "a") as f:
        f["channels/acceleration"].attrs["fs"] = 5000.0
    return {"two.h5": None, "int16.h5": None, "float32.h5": None, "float16.h5": None,
            "nan.h5": None, "inf.h5": None, "nofs.h5": 5000.0, "bytes_unit.h5": None,
            "lengths.h5": None, "chunked.h5": None}


def outcome(read: Callable[..., object], path: Path, fs_hz: float | None) -> dict:
    """What reading ``path`` gives: the series (digests of its arrays) or the error's message
    (the path in it written ``<path>``)."""
    from highrate.errors import UserError

    try:
        series = read(path, fs_hz=fs_hz)
    except UserError as exc:
        return {"error": str(exc).replace(str(path), "<path>")}
    return {
        "fs_hz": repr(float(series.fs_hz)),
        "t0_s": repr(float(series.t0_s)),
        "units": dict(series.units),
        "channels": {name: digest(values) for name, values in series.channels.items()},
    }


def digest(values: np.ndarray) -> str:
    """SHA-256 of an array's float64 bytes (its length and every bit of every sample)."""
    array = np.ascontiguousarray(values, dtype=np.float64)
    return f"{array.size}:" + hashlib.sha256(array.tobytes()).hexdigest()


def all_outcomes(read: Callable[..., object], folder: Path) -> dict[str, dict]:
    """Every case written into ``folder`` and read with ``read``: name -> outcome."""
    results = {}
    for name, (content, fs) in {**edge_cases(), **fuzz_cases()}.items():
        path = folder / name
        path.write_bytes(content)
        results[name] = outcome(read, path, fs)
    for name, fs in hdf5_cases(folder).items():
        results[name] = outcome(read, folder / name, fs)
    return results


def recordings() -> dict[str, Path]:
    """The DROPBEAR recordings at hand: the two the package ships (gzip) and the data set's four
    text files when its folder is there: oracle key -> path."""
    from importlib import resources

    from tests.conftest import SHARED_DATA, SHIPPED_RECORDINGS

    found = {}
    for name in SHIPPED_RECORDINGS:
        with resources.as_file(resources.files("highrate") / "data" / "dropbear-ds8"
                               / f"{name}.txt.gz") as path:
            found[f"shipped/{name}.txt.gz"] = Path(path)
    for path in sorted(SHARED_DATA.glob("*_test*.txt")):
        found[f"shared/{path.name}"] = path
    return found


def main() -> None:
    """Rewrite the oracle from `read_time_series` as it reads today (see the module notes)."""
    from highrate.io.readers import read_time_series

    with tempfile.TemporaryDirectory() as folder:
        results = all_outcomes(read_time_series, Path(folder))
    for key, path in recordings().items():
        results[key] = outcome(read_time_series, path, None)
    ORACLE.write_text(json.dumps(results, indent=1, sort_keys=True) + "\n")
    errors = sum("error" in r for r in results.values())
    print(f"{len(results)} cases ({errors} errors) -> {ORACLE}", file=sys.stderr)


if __name__ == "__main__":
    main()
