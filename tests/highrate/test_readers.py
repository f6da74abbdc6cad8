"""Readers: DROPBEAR text, CSV, HDF5; errors name the file and the line or column."""

from __future__ import annotations

import gzip
import os
import re
from pathlib import Path

import h5py
import numpy as np
import pytest

from highrate.errors import UserError
from highrate.io.readers import (
    TimeSeries,
    acceleration_from_volts,
    detect_format,
    position_from_volts,
    read_time_series,
)
from highrate.io.readers.checks import check_time_column, printed_step
from highrate.io.units import G_N

HEADER = (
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


def _dropbear_text(n: int = 50, fs: float = 5000.0, rate_in_header: str | None = None) -> str:
    t = np.arange(n) / fs
    a = np.sin(2 * np.pi * 26.0 * t)
    rows = "".join(
        f"{a[i]:.5E}\t{0.5 * a[i]:.5E}\t{1.2 + 0.001 * i:.5E}\t{t[i]:.5E}\n" for i in range(n)
    )
    return HEADER.format(fs=rate_in_header or f"{fs:g}") + rows


def test_dropbear_round_trip_values_rate_units(tmp_path: Path) -> None:
    path = tmp_path / "test0.txt"
    path.write_text(_dropbear_text())
    ts = read_time_series(path)
    assert detect_format(path) == "dropbear"
    assert ts.fs_hz == 5000.0
    assert list(ts.channels) == ["Low G Accel", "Accel", "PinLoc"]  # Time is implied by fs
    assert ts.units["PinLoc"] == "V"
    t = np.arange(50) / 5000.0
    # %.5E keeps 6 significant digits: relative error below 5e-6
    np.testing.assert_allclose(ts.channel("Low G Accel"), np.sin(2 * np.pi * 26 * t), atol=5e-6)
    np.testing.assert_allclose(ts.time_s, t)


def test_dropbear_gzip_copy_reads_the_same(tmp_path: Path) -> None:
    text = _dropbear_text()
    (tmp_path / "a.txt").write_text(text)
    (tmp_path / "a.txt.gz").write_bytes(gzip.compress(text.encode()))
    plain = read_time_series(tmp_path / "a.txt")
    packed = read_time_series(tmp_path / "a.txt.gz")
    for name in plain.channels:
        np.testing.assert_array_equal(plain.channels[name], packed.channels[name])


@pytest.mark.parametrize("newline", ["\r\n", "\r"])
def test_dropbear_windows_and_classic_mac_line_ends_read_the_same(tmp_path: Path,
                                                                  newline: str) -> None:
    text = _dropbear_text()
    (tmp_path / "unix.txt").write_text(text)
    (tmp_path / "other.txt").write_bytes(text.replace("\n", newline).encode())
    unix, other = read_time_series(tmp_path / "unix.txt"), read_time_series(tmp_path / "other.txt")
    assert other.fs_hz == unix.fs_hz and list(other.channels) == list(unix.channels)
    for name in unix.channels:
        np.testing.assert_array_equal(other.channels[name], unix.channels[name])


@pytest.mark.parametrize("newline", ["\r\n", "\r"])
def test_csv_windows_and_classic_mac_line_ends_read_the_same(tmp_path: Path,
                                                             newline: str) -> None:
    text = "time,a,b\n" + "".join(f"{i / 100.0!r},{i}.5,{-i}\n" for i in range(20))
    (tmp_path / "unix.csv").write_text(text)
    (tmp_path / "other.csv").write_bytes(text.replace("\n", newline).encode())
    unix, other = read_time_series(tmp_path / "unix.csv"), read_time_series(tmp_path / "other.csv")
    assert other.fs_hz == unix.fs_hz == 100.0
    for name in ("a", "b"):
        np.testing.assert_array_equal(other.channels[name], unix.channels[name])


def test_one_pass_parse_equals_the_line_by_line_walk() -> None:
    # The C fast path and the fallback walk (which names bad lines) read numbers alike.
    from highrate.io.readers.text_parse import parse_fast, parse_numbers

    rng = np.random.default_rng(3)
    values = rng.standard_normal((500, 4)) * 10.0 ** rng.integers(-6, 6, (500, 4))
    body = "\n".join("\t".join(f"{v:.5E}" for v in row) for row in values)
    fast = parse_fast(body, 4, None)
    assert fast is not None
    slow = np.array([[float(v) for v in line.split()] for line in body.splitlines()])
    np.testing.assert_array_equal(fast, slow)
    np.testing.assert_allclose(fast, values, rtol=5e-6)
    # a block that does not parse whole, or not ncol per line: no fast result
    assert parse_fast(body + "\n1\t2\t3", 4, None) is None
    assert parse_fast(body.replace("E", "x", 1), 4, None) is None
    with pytest.raises(UserError, match="line 510 has 3 values"):
        parse_numbers(body + "\n1\t2\t3", 10, 4, "x", None)


def test_dropbear_truncated_last_line_names_the_line(tmp_path: Path) -> None:
    text = _dropbear_text(n=20)
    path = tmp_path / "cut.txt"
    path.write_text(text[: text.rstrip().rfind("\t")])  # last row loses its time value
    with pytest.raises(UserError, match=r"cut\.txt: line 29 has 3 values, expected 4"):
        read_time_series(path)


def test_dropbear_junk_in_data_names_the_line(tmp_path: Path) -> None:
    lines = _dropbear_text(n=20).splitlines()
    lines[14] = "1.0\tabc\t1.0\t1.0"
    path = tmp_path / "junk.txt"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(UserError, match=r"junk\.txt: line 15 is not numeric"):
        read_time_series(path)


def test_dropbear_header_rate_disagrees_with_time_column(tmp_path: Path) -> None:
    path = tmp_path / "rate.txt"
    path.write_text(_dropbear_text(fs=5000.0, rate_in_header="2500"))
    with pytest.raises(UserError, match=r"rate\.txt: column 'Time' is not uniformly sampled"):
        read_time_series(path)


def test_dropbear_bad_or_contradicted_rate(tmp_path: Path) -> None:
    path = tmp_path / "bad.txt"
    path.write_text(_dropbear_text(rate_in_header="fast"))
    with pytest.raises(UserError, match="line 4: sample rate 'fast' is not a number"):
        read_time_series(path)
    good = tmp_path / "good.txt"
    good.write_text(_dropbear_text())
    with pytest.raises(UserError, match="given as 4000 Hz but the file says 5000 Hz"):
        read_time_series(good, fs_hz=4000.0)


def test_dropbear_missing_rate_line_is_named(tmp_path: Path) -> None:
    lines = _dropbear_text().splitlines()
    lines[3] = "Sampling Frequency -"
    path = tmp_path / "norate.txt"
    path.write_text("\n".join(lines) + "\n")
    assert detect_format(path) == "dropbear"
    with pytest.raises(UserError, match=r"norate\.txt: line 4 should read 'Sampling Frequency"):
        read_time_series(path)


@pytest.mark.parametrize("dropped", [[8], [7, 8]])
def test_dropbear_header_without_its_junk_lines_keeps_every_sample(tmp_path: Path,
                                                                     dropped: list[int]) -> None:
    # lines 8-9 carry junk; in a file written without them, the rows there are data and are
    # read as data (skipping the format's nine header lines would silently keep 49 or 48 of 50)
    lines = _dropbear_text().splitlines()
    kept = [line for i, line in enumerate(lines) if i not in dropped]
    path = tmp_path / "short.txt"
    path.write_text("\n".join(kept) + "\n")
    ts = read_time_series(path)
    assert ts.channel("PinLoc").size == 50
    assert ts.channel("PinLoc")[0] == pytest.approx(1.2) and ts.t0_s == 0.0
    # and a bad row names its own line of the file
    kept[len(kept) - 50 + 3] = "1.0\t2.0"
    path.write_text("\n".join(kept) + "\n")
    with pytest.raises(UserError, match=rf"line {len(kept) - 50 + 4}\b"):
        read_time_series(path)


def test_dropbear_header_line_of_numbers_alone_is_still_header(tmp_path: Path) -> None:
    # line 8 written as "0\t0\t0\t0" (a junk line that happens to parse), line 9 blank: the
    # header is the format's 9 lines, and all 50 rows are read
    lines = _dropbear_text().splitlines()
    lines[7] = "0\t0\t0\t0"
    path = tmp_path / "numeric8.txt"
    path.write_text("\n".join(lines) + "\n")
    assert read_time_series(path).channel("PinLoc").size == 50


def test_dropbear_short_header_with_rows_ending_in_a_tab(tmp_path: Path) -> None:
    lines = _dropbear_text().splitlines()
    kept = lines[:7] + [row + "\t" for row in lines[9:]]
    path = tmp_path / "tabbed.txt"
    path.write_text("\n".join(kept) + "\n")
    ts = read_time_series(path)
    assert ts.channel("PinLoc").size == 50 and ts.t0_s == 0.0


def test_dropbear_blank_line_after_the_header_is_named_as_such(tmp_path: Path) -> None:
    lines = _dropbear_text().splitlines()
    path = tmp_path / "blank10.txt"
    path.write_text("\n".join(lines[:9] + [""] + lines[9:]) + "\n")
    with pytest.raises(UserError, match=r"blank10\.txt: line 10 is empty \(the data should "
                                        r"start there, right after the header\)"):
        read_time_series(path)


def test_dropbear_header_with_a_line_added_on_top_says_where_the_rate_is(tmp_path: Path) -> None:
    path = tmp_path / "extra.txt"
    path.write_text("exported by a logger\n" + _dropbear_text())
    with pytest.raises(UserError, match=r"extra\.txt: a DROPBEAR header has 'Sampling Frequency"
                                        r" - <Hz>' on line 4, this file has it on line 5"):
        read_time_series(path)


def test_dropbear_time_tolerance_follows_printed_precision(tmp_path: Path) -> None:
    # At t ~ 14 s, %.5E rounds time to 1e-4 s (half a sample): that must not be "non-uniform".
    fs = 5000.0
    n0 = 69990
    t = (n0 + np.arange(10)) / fs
    rows = "".join(f"0.0\t0.0\t1.0\t{ti:.5E}\n" for ti in t)
    path = tmp_path / "late.txt"
    path.write_text(HEADER.format(fs="5000") + rows)
    ts = read_time_series(path)
    assert ts.t0_s == pytest.approx(t[0], abs=1e-4)


def test_missing_channel_message_lists_channels(tmp_path: Path) -> None:
    path = tmp_path / "t.txt"
    path.write_text(_dropbear_text())
    ts = read_time_series(path)
    with pytest.raises(UserError, match=r"t\.txt: no channel 'Speed'; its channels: "):
        ts.channel("Speed")


def test_csv_with_time_column_and_units(tmp_path: Path) -> None:
    fs = 2000.0
    t = np.arange(100) / fs
    x = np.cos(2 * np.pi * 30 * t)
    path = tmp_path / "s.csv"
    lines = ["time [s],acceleration [m/s^2],pin_position [m]"]
    lines += [f"{float(ti)!r},{float(xi)!r},0.1" for ti, xi in zip(t, x, strict=True)]
    path.write_text("\n".join(lines) + "\n")
    ts = read_time_series(path)
    assert ts.fs_hz == fs
    assert ts.units == {"acceleration": "m/s^2", "pin_position": "m"}
    np.testing.assert_array_equal(ts.channel("acceleration"), x)


@pytest.mark.parametrize("t0", [0.0, 1234.5])
def test_csv_time_printed_to_the_microsecond_gives_its_rate(tmp_path: Path, t0: float) -> None:
    """A 12.8 kS/s DAQ that prints its time to 1 us: the steps read 78 or 79 us (the median
    78, 12820.5 Hz), the slope 78.125 us. The rate is the slope's, and a --fs that says so
    agrees with it."""
    fs = 12800.0
    n = 80_000  # past the rows the rate is taken from, so the whole column is checked by it
    t = t0 + np.arange(n) / fs
    path = tmp_path / "daq.csv"
    path.write_text("Time (s),acceleration\n" + "".join(f"{ti:.6f},0.5\n" for ti in t))
    assert read_time_series(path).fs_hz == fs
    assert read_time_series(path, fs_hz=fs).fs_hz == fs
    with pytest.raises(UserError, match="sample rate given as 12900 Hz but column"):
        read_time_series(path, fs_hz=12900.0)
    # a missing row is named at its line, with or without the rate given
    gappy = tmp_path / "gap.csv"
    gappy.write_text("Time (s),acceleration\n"
                     + "".join(f"{ti:.6f},0.5\n" for ti in np.delete(t, 1000)))
    for given in (None, fs):
        with pytest.raises(UserError, match=r"not uniformly sampled at 12800 Hz: line 1002 "):
            read_time_series(gappy, fs_hz=given)


def test_a_missing_row_is_found_late_in_a_long_file_and_in_an_epoch_time(tmp_path: Path) -> None:
    """Six decimals round every time to 1e-6 s, so a missing row is one sample off the grid
    anywhere: 3.5 s into a 51.2 kS/s file (past the 2.9 s where six significant digits would
    round by more than a sample), and in a time column that counts from the epoch."""
    fs = 51200.0
    t = np.arange(int(4 * fs)) / fs
    late = tmp_path / "late.csv"
    late.write_text("time [s],acceleration\n"
                    + "".join(f"{ti:.6f},0.5\n" for ti in np.delete(t, int(3.5 * fs))))
    with pytest.raises(UserError, match=rf"late\.csv: column 'time \[s\]' is not uniformly "
                                        rf"sampled at 51200 Hz: line {int(3.5 * fs) + 2} "):
        read_time_series(late)
    epoch = 1.7e9 + np.arange(3000) / 1000.0
    clean = tmp_path / "epoch.csv"
    clean.write_text("time [s],acceleration\n" + "".join(f"{ti:.6f},0.5\n" for ti in epoch))
    ts = read_time_series(clean)
    assert ts.fs_hz == 1000.0 and ts.t0_s == 1.7e9
    gappy = tmp_path / "epoch_gap.csv"
    gappy.write_text("time [s],acceleration\n"
                     + "".join(f"{ti:.6f},0.5\n" for ti in np.delete(epoch, 2000)))
    with pytest.raises(UserError, match=r"sampled at 1000 Hz: line 2002 has t = 1\.7e\+09 s"):
        read_time_series(gappy)


def test_a_time_is_held_to_the_digits_its_column_prints() -> None:
    """A value's last printed digit is the largest power of ten it is a multiple of; one that
    ends in zeros is held to its predecessor's digit in the same decade, not across one."""
    values = np.array([14.0002, 1734567890.123456, 0.0140002, 2.5e-4, 9.99982, 100.0, 0.0, -3.5])
    np.testing.assert_allclose(
        printed_step(values), [1e-4, 1e-6, 1e-7, 1e-5, 1e-5, 100.0, 0.0, 0.1], rtol=1e-12)
    # 0.5996 then 6.00000000E-01 (the last row a sample late) is refused; 0.0006 then 0.001 (a
    # decade up, where three decimals could have printed 0.0008) only on the row after
    with pytest.raises(UserError, match="line 3 has t = 0.6 s, expected 0.5998 s"):
        check_time_column(np.array([0.5994, 0.5996, 0.6]), 5000.0, "f", 1, "t")
    check_time_column(np.array([0.0004, 0.0006, 0.001]), 5000.0, "f", 1, "t")
    with pytest.raises(UserError, match="line 4 has t = 0.0012 s"):
        check_time_column(np.array([0.0004, 0.0006, 0.001, 0.0012]), 5000.0, "f", 1, "t")
    # the row before a block, from the block before it
    with pytest.raises(UserError, match="line 7 has t = 0.6 s"):
        check_time_column(np.array([0.6]), 5000.0, "f", 7, "t", t0=0.5994, offset=2,
                          before=0.5996)


def test_a_csv_header_beyond_the_csv_field_limit_is_one_line(tmp_path: Path) -> None:
    path = tmp_path / "long.csv"
    path.write_text("time [s]," + "x" * 200_000 + "\n0,1\n")
    with pytest.raises(UserError, match=r"long\.csv: line 1 is no CSV header row \(field larger"):
        read_time_series(path)


def test_a_tab_separated_export_reads_as_its_csv(tmp_path: Path) -> None:
    rng = np.random.default_rng(4)
    rows = [(i / 1000.0, float(a), 0.1) for i, a in enumerate(rng.standard_normal(500))]
    for name, sep in (("c.csv", ","), ("t.tsv", "\t"), ("t.txt", "\t")):
        (tmp_path / name).write_text(
            sep.join(["time [s]", "acceleration [g]", "pin_position [mm]"]) + "\n"
            + "".join(sep.join(f"{v!r}" for v in row) + "\n" for row in rows))
    comma = read_time_series(tmp_path / "c.csv")
    for name in ("t.tsv", "t.txt"):
        tabs = read_time_series(tmp_path / name)
        assert tabs.fs_hz == comma.fs_hz == 1000.0 and tabs.units == comma.units
        for channel in ("acceleration", "pin_position"):
            np.testing.assert_array_equal(tabs.channel(channel), comma.channel(channel))
    # names with commas in a tab-separated header; the last row's empty cells are missing
    (tmp_path / "n.tsv").write_text("time [s]\tacceleration, x [g]\tpin_position [m]\n"
                                    "0\t1\t0.2\n0.001\t2\t0.2\n0.002\t3\t\n")
    named = read_time_series(tmp_path / "n.tsv")
    np.testing.assert_array_equal(named.channel("acceleration, x"), [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(named.channel("pin_position"), [0.2, 0.2, np.nan])
    (tmp_path / "d.tsv").write_text("time\tacceleration\n0,000\t0,50\n0,001\t1,50\n")
    with pytest.raises(UserError, match=r"line 2 writes its numbers with decimal commas "):
        read_time_series(tmp_path / "d.tsv")
    (tmp_path / "s.csv").write_text("time;acceleration\n0;1\n0,001;2\n")
    with pytest.raises(UserError, match="separated by semicolons; a CSV file here separates "
                                        "them by commas or tabs"):
        read_time_series(tmp_path / "s.csv")


def test_csv_without_time_needs_rate(tmp_path: Path) -> None:
    path = tmp_path / "n.csv"
    path.write_text("acceleration\n1.0\n2.0\n3.0\n")
    with pytest.raises(UserError, match=r"n\.csv: no time column"):
        read_time_series(path)
    assert read_time_series(path, fs_hz=100.0).fs_hz == 100.0
    with pytest.raises(UserError, match="positive"):
        read_time_series(path, fs_hz=-1.0)


def test_csv_non_uniform_time_names_line(tmp_path: Path) -> None:
    path = tmp_path / "g.csv"
    t = list(np.arange(10) * 0.001)
    t[6] += 0.0004  # a 0.4-sample jitter at data row 7 = file line 8
    path.write_text("time,a\n" + "".join(f"{float(ti)!r},0\n" for ti in t))
    with pytest.raises(UserError, match=r"g\.csv: column 'time' is not uniformly .* line 8"):
        read_time_series(path)


def test_csv_short_row(tmp_path: Path) -> None:
    path = tmp_path / "r.csv"
    path.write_text("time,a,b\n0,1,2\n0.1,1\n")
    with pytest.raises(UserError, match=r"r\.csv: line 3 has 2 values, expected 3"):
        read_time_series(path)


def test_csv_missing_samples_read_as_nan(tmp_path: Path) -> None:
    # empty cells and "nan" are missing samples: NaN, for the estimator to skip
    path = tmp_path / "gaps.csv"
    path.write_text("time,a,b\n0.000,1.5,2\n0.001,,3\n0.002,nan,NaN\n0.003, NAN ,4\n0.004,5,\n")
    ts = read_time_series(path)
    assert ts.fs_hz == 1000.0 and ts.samples == 5
    np.testing.assert_array_equal(ts.channel("a"), [1.5, np.nan, np.nan, np.nan, 5.0])
    np.testing.assert_array_equal(ts.channel("b"), [2.0, 3.0, np.nan, 4.0, np.nan])
    # the fast path (no empty cell, only "nan" text) gives the same
    fast = tmp_path / "fast.csv"
    fast.write_text("a\n1\nnan\n3\n")
    np.testing.assert_array_equal(read_time_series(fast, fs_hz=10.0).channel("a"), [1, np.nan, 3])


@pytest.mark.parametrize(
    ("rows", "message"),
    [
        ("0,1\n0.001,abc\n0.002,3\n", r"bad\.csv: line 3 is not numeric: '0\.001,abc'"),
        ("0,1\n0.001,n/a\n0.002,3\n", r"bad\.csv: line 3 is not numeric"),
        ("0,1\n0.001,inf\n0.002,3\n", r"bad\.csv: line 3 holds a non-finite value \(inf\)"),
        ("0,1\n0.001,2\n\n0.003,3\n", r"bad\.csv: line 4 is empty"),
        ("0,1\n,2\n0.002,3\n", r"bad\.csv: column 'time' has no finite time on line 3"),
        ("0,1\n0.001,2\nnan,3\n", r"bad\.csv: column 'time' has no finite time on line 4"),
        ("0,1\n0.001,2\n-inf,3\n", r"bad\.csv: line 4 holds a non-finite value"),
    ],
)
def test_csv_malformed_text_and_missing_time_are_refused(
    tmp_path: Path, rows: str, message: str
) -> None:
    path = tmp_path / "bad.csv"
    path.write_text("time,a\n" + rows)
    with pytest.raises(UserError, match=message):
        read_time_series(path)


def test_dropbear_nan_is_still_refused(tmp_path: Path) -> None:
    lines = _dropbear_text(n=20).splitlines()
    lines[14] = "1.0\tnan\t1.0\t" + lines[14].split("\t")[3]
    path = tmp_path / "nan.txt"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(UserError, match=r"nan\.txt: line 15 holds a non-finite value"):
        read_time_series(path)


def _write_h5(path: Path, rates: dict[str, float], lengths: dict[str, int]) -> None:
    with h5py.File(path, "w") as f:
        for name, fs in rates.items():
            g = f.create_group(f"channels/{name}")
            g.create_dataset("data", data=np.linspace(0, 1, lengths[name]))
            g.attrs["fs"] = fs
            g.attrs["unit_str"] = "m/s^2"


def test_hdf5_layout(tmp_path: Path) -> None:
    path = tmp_path / "ts.h5"
    _write_h5(
        path,
        {"acceleration": 25600.0, "pin_position": 25600.0},
        {"acceleration": 7, "pin_position": 7},
    )
    ts = read_time_series(path)
    assert detect_format(path) == "hdf5"
    assert ts.fs_hz == 25600.0 and ts.units["acceleration"] == "m/s^2"
    np.testing.assert_array_equal(ts.channel("acceleration"), np.linspace(0, 1, 7))


def test_hdf5_errors(tmp_path: Path) -> None:
    path = tmp_path / "mixed.h5"
    _write_h5(path, {"a": 100.0, "b": 200.0}, {"a": 5, "b": 5})
    with pytest.raises(UserError, match="different rates"):
        read_time_series(path)
    path = tmp_path / "nofs.h5"
    with h5py.File(path, "w") as f:
        f.create_group("channels/a").create_dataset("data", data=np.zeros(3))
    with pytest.raises(UserError, match=r"nofs\.h5: /channels/a has no attribute 'fs' .*--fs"):
        read_time_series(path)
    # the caller's rate fills a missing attribute, and must agree with the ones that are there
    assert read_time_series(path, fs_hz=250.0).fs_hz == 250.0
    with h5py.File(path, "a") as f:
        g = f.create_group("channels/b")
        g.create_dataset("data", data=np.ones(3))
        g.attrs["fs"] = 100.0
    with pytest.raises(UserError, match=r"--fs 250 Hz \(for /channels/a, which has no fs "
                       r"attribute\) disagrees with /channels/b fs = 100 Hz"):
        read_time_series(path, fs_hz=250.0)
    assert read_time_series(path, fs_hz=100.0).fs_hz == 100.0


def test_an_hdf5_file_of_another_layout_is_named_with_what_it_holds(tmp_path: Path) -> None:
    path = tmp_path / "foreign.h5"
    with h5py.File(path, "w") as f:
        f.create_dataset("acc", data=np.zeros(3))
        f.create_group("Recording").create_dataset("time", data=np.zeros(3))
    with pytest.raises(UserError) as info:
        read_time_series(path)
    assert str(info.value).startswith(
        f"{path}: no group /channels with channel groups in it (its root holds Recording, acc): "
        "not a highrate time series, whose channels are /channels/NAME/data")
    assert "write_time_series" in str(info.value)
    with h5py.File(path, "w"):
        pass
    with pytest.raises(UserError, match=r"\(the file is empty\): not a highrate time series"):
        read_time_series(path)
    with h5py.File(path, "w") as f:  # a crafted name cannot start a line of its own
        f.create_dataset("bad\nhighrate estimate: done", data=np.zeros(3))
    with pytest.raises(UserError) as info:
        read_time_series(path)
    assert "\n" not in str(info.value)


def test_hdf5_nan_is_a_missing_sample_inf_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "gaps.h5"
    values = np.array([0.0, np.nan, 2.0, np.nan])
    with h5py.File(path, "w") as f:
        g = f.create_group("channels/acceleration")
        g.create_dataset("data", data=values)
        g.attrs["fs"] = 100.0
    np.testing.assert_array_equal(read_time_series(path).channel("acceleration"), values)
    with h5py.File(path, "a") as f:
        f["channels/acceleration/data"][2] = np.inf
    with pytest.raises(UserError, match=r"gaps\.h5: /channels/acceleration/data holds an infinite"):
        read_time_series(path)


def test_volts_to_si() -> None:
    # 2 V/g: 2 V is one standard gravity.
    sens = 2.0 / G_N
    assert acceleration_from_volts(np.array([2.0]), sens)[0] == pytest.approx(9.80665)
    np.testing.assert_allclose(
        position_from_volts(np.array([0.0, 1.0]), 0.0234, 0.055), [0.055, 0.0784]
    )
    with pytest.raises(UserError):
        acceleration_from_volts(np.ones(2), 0.0)


def test_shipped_trial_reads_with_expected_shape(shipped_recording) -> None:
    ts = read_time_series(shipped_recording("steps10_test0"))
    assert ts.fs_hz == 5000.0 and ts.samples == 70000
    assert set(ts.channels) == {"Low G Accel", "Accel", "PinLoc"}
    pin = ts.channel("PinLoc")
    # 0-5 V transducer, roller starts at home near 1.2 V (README)
    assert 0.0 < pin.min() and pin.max() < 5.0
    assert np.median(pin[:2500]) == pytest.approx(1.227, abs=0.01)
    # a 14-bit ADC over +-10 V: every value is a multiple of 1.2207 mV
    steps = ts.channel("Low G Accel") / (20.0 / 2**14)
    assert np.max(np.abs(steps - np.round(steps))) < 0.01


@pytest.mark.parametrize("text, message", [
    ("time,a\n0,1\n0.0002,2\n0.0004,3,\n", "line 4 has 3 values, expected 2"),  # last row
    ("time,a\n0,1\n0.0002,nan(1)\n0.0004,3\n", "line 3 is not numeric"),  # C's NaN payload
    ("a,b\n1,10\n2,20,99\n3\n4,40\n", "line 3 has 3 values, expected 2"),  # totals agree
])
def test_csv_rows_that_numpy_alone_would_accept_are_named(tmp_path: Path, text: str,
                                                          message: str) -> None:
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(UserError, match=rf"bad\.csv: {message}"):
        read_time_series(path, fs_hz=5000.0)


def test_dropbear_shifted_rows_are_named_not_read(tmp_path: Path) -> None:
    # one row with a value too many and one with a value too few: the total count agrees
    lines = _dropbear_text(n=12).splitlines()
    lines[11] += "\t1.0"
    lines[13] = lines[13].rsplit("\t", 1)[0]
    path = tmp_path / "shift.txt"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(UserError, match=r"shift\.txt: line 12 has 5 values, expected 4"):
        read_time_series(path)


def test_field_count_check_across_chunk_cuts(monkeypatch) -> None:
    import highrate.io.readers.text_parse as readers

    monkeypatch.setattr(readers, "_CHECK_CHUNK", 5)  # cuts inside and between lines
    good = "1 2\n3  4\n\t5 6\n7 8"
    np.testing.assert_array_equal(readers.parse_fast(good, 2, None), [[1, 2], [3, 4], [5, 6],
                                                                       [7, 8]])
    np.testing.assert_array_equal(readers.parse_fast("1,2\n3,4\n5,6", 2, ","),
                                  [[1, 2], [3, 4], [5, 6]])
    for bad in ("1 2\n3\n5 6", "1 2\n\n5 6", "1 2\n3 4 5\n6 7", "1 2\n3 4\n\n"):
        assert readers.parse_fast(bad, 2, None) is None, bad  # the walk then names the line
    assert readers.parse_fast("1,2\n3,4,\n5,6", 2, ",") is None


@pytest.mark.parametrize("chunk", [1, 7, 50, 333])
def test_block_parse_equals_one_block_and_names_lines_across_cuts(tmp_path, monkeypatch, chunk):
    # Blocks of `chunk` bytes (cut after whole lines) read exactly what one block reads, for
    # both formats and every line end; a bad line is still named with its file line number.
    import highrate.io.readers.text_parse as readers

    text = _dropbear_text(n=40)
    csv_text = "time,acceleration\n" + "".join(f"{i / 1000},{np.sin(i):.6f}\n" for i in range(40))
    cases = {"d.txt": text, "c.csv": csv_text,
             "crlf.txt": text.replace("\n", "\r\n"), "cr.csv": csv_text.replace("\n", "\r")}
    whole = {}
    for name, content in cases.items():
        (tmp_path / name).write_bytes(content.encode())
        whole[name] = read_time_series(tmp_path / name, fs_hz=None)
    monkeypatch.setattr(readers, "_CHECK_CHUNK", chunk)
    for name in cases:
        blocks = read_time_series(tmp_path / name)
        assert blocks.fs_hz == whole[name].fs_hz and blocks.t0_s == whole[name].t0_s
        for channel, values in whole[name].channels.items():
            np.testing.assert_array_equal(blocks.channels[channel], values, err_msg=name)
    lines = text.splitlines()
    lines[9 + 27] = lines[9 + 27].replace("E", "x", 1)  # data line 28 = file line 37
    bad = tmp_path / "bad.txt"
    bad.write_text("\n".join(lines) + "\n")
    with pytest.raises(UserError, match=r"bad\.txt: line 37 is not numeric"):
        read_time_series(bad)


def _read_cases(folder: Path, cases: dict[str, bytes]) -> dict[str, TimeSeries]:
    """Each file name -> bytes written into `folder` and read back."""
    read = {}
    for name, content in cases.items():
        (folder / name).write_bytes(content)
        read[name] = read_time_series(folder / name)
    return read


def test_a_cr_header_over_lf_data_and_trailing_unicode_space(tmp_path) -> None:
    # A bare CR in the header (a CR-only file with an LF at its end, or a CR header written
    # over LF data) reads with universal newlines, and trailing white space counts as
    # str.rstrip counts it (U+00A0, U+0085, U+2028, 0x1c), not only ASCII space.
    cases = {
        "a.csv": b"time,a\r0,1\n0.001,2\n",
        "b.csv": b"time,a\r0,1\r0.001,2\n",
        "c.csv": b"time,a\n0,1\n0.001,2\n\xc2\xa0",
        "d.csv": b"time,a\n0,1\n0.001,2\n\x1c\xe2\x80\xa8 \n",
        "e.txt": (b"C:\\x\rP\rS\rSampling Frequency - 1000\rdate\rTime\ta\rSec\tVoltage\rx\ry\r"
                  b"0\t1\n0.001\t2\n"),
        "f.txt": b"C:\\x\nP\nS\nSampling Frequency - 1000\nd\nTime\ta\nSec\tV\nx\ny\n"
                 b"0\t1\n0.001\t2\n\xc2\x85",
    }
    for name, series in _read_cases(tmp_path, cases).items():
        assert series.fs_hz == 1000.0, name
        np.testing.assert_array_equal(series.channel("a"), [1.0, 2.0], err_msg=name)
    path = tmp_path / "g.csv"
    path.write_bytes(b"time,a\n\xc2\xa0\nabc,def\n")
    with pytest.raises(UserError, match=r"line 3 holds no number \('abc,def'\)"):
        read_time_series(path)


def test_blank_csv_cells_are_missing_samples_not_minus_one(tmp_path) -> None:
    # numpy's parser reads a field of white space only as -1 without a word
    cases = {
        "crlf.csv": b"time,acceleration,pinloc\r\n0,1,\r\n0.001,2,5\r\n0.002,3,6\r\n",
        "space.csv": b"time,acceleration,pinloc\n0,1, \n0.001,\t,5\n0.002,3,6\n",
    }
    read = _read_cases(tmp_path, cases)
    for name, series in read.items():
        np.testing.assert_array_equal(series.channel("pinloc"), [np.nan, 5.0, 6.0], err_msg=name)
    np.testing.assert_array_equal(read["space.csv"].channel("acceleration"), [1.0, np.nan, 3.0])
    one = tmp_path / "one.csv"
    one.write_bytes(b"acceleration\n1\n \n3\n")  # a line of white space is empty, not missing
    with pytest.raises(UserError, match=r"one\.csv: line 3 is empty"):
        read_time_series(one, fs_hz=100.0)


def test_trailing_multibyte_space_longer_than_the_first_window(tmp_path) -> None:
    for tail in ("\u2028" * 100, "\u00a0" * 300 + " "):  # the window first cuts a character
        path = tmp_path / "t.csv"
        path.write_bytes(b"a,b\n1,2\n3,4\n" + tail.encode())
        np.testing.assert_array_equal(read_time_series(path, fs_hz=10.0).channel("b"), [2, 4])


def test_a_units_row_is_named_as_such(tmp_path) -> None:
    path = tmp_path / "u.csv"
    path.write_text("time,acceleration\ns,m/s^2\n0,1\n0.001,2\n")
    with pytest.raises(UserError, match=r"line 2 holds no number \('s,m/s\^2'\): a units row\? "
                                        r"put each unit in the header row as 'name \[unit\]'"):
        read_time_series(path)


@pytest.mark.parametrize(("content", "message"), [
    (b"a,b\n1,\x0c\n2,3\n", "line 3 is empty"),
    (b"c0,c1\n4,4\r\n\x0b,1\r\n4,4\r\n", "line 3 is empty"),
    (b"c0,c1,c2\n1,\r,1\n4,4,4\n", "line 2 has 2 values, expected 3"),
])
def test_vt_ff_and_a_lone_cr_in_a_csv_line_are_never_read_as_numbers(tmp_path, content,
                                                                      message) -> None:
    # numpy reads a cell of VT or FF as -1; and VT, FF and a lone CR are line breaks to the
    # walk (str.splitlines) and to Python's csv module: such blocks go to the walk, which names
    # the line
    path = tmp_path / "x.csv"
    path.write_bytes(content)
    with pytest.raises(UserError, match=message):
        read_time_series(path, fs_hz=100.0)


# --------------------------------------------------------------------------------------------
# malformed HDF5 data, implausible rates, recordings on a pipe


def _h5_channel(path: Path, fs=5000.0) -> h5py.Group:
    """An open file with one channel group /channels/acceleration (the caller adds 'data')."""
    f = h5py.File(path, "w")
    g = f.create_group("channels/acceleration")
    if fs is not None:
        g.attrs["fs"] = fs
    g.attrs["unit_str"] = "m/s^2"
    return g


_BAD_DATA = {
    "group": (lambda g: g.create_group("data"), "is a group, not a dataset"),
    "soft_link": (lambda g: g.__setitem__("data", h5py.SoftLink("/nowhere")),
                  "soft link to '/nowhere'"),
    "external_link": (lambda g: g.__setitem__("data", h5py.ExternalLink("missing.h5", "/x")),
                      "external link to missing.h5:/x"),
    "strings": (lambda g: g.create_dataset("data", data=np.array([b"abc"] * 10)), "strings"),
    "compound": (lambda g: g.create_dataset(
        "data", data=np.zeros(10, dtype=[("a", "f8"), ("b", "f8")])), "compound"),
    "vlen": (lambda g: g.create_dataset("data", (3,), dtype=h5py.vlen_dtype(np.float64)),
             "variable-length"),
    "empty": (lambda g: g.create_dataset("data", data=h5py.Empty("f8")), "null dataspace"),
    "complex": (lambda g: g.create_dataset("data", data=np.ones(10) + 1j), "complex"),
    "bool": (lambda g: g.create_dataset("data", data=np.ones(10, dtype=bool)), "booleans"),
}


@pytest.mark.parametrize("case", sorted(_BAD_DATA))
def test_hdf5_malformed_data_is_one_line_naming_the_dataset(tmp_path: Path, case: str) -> None:
    # each is one line, not an internal error (KeyError, TypeError, ValueError) nor, for complex
    # and boolean data, a silent read (the imaginary part dropped, True as 1.0)
    build, words = _BAD_DATA[case]
    path = tmp_path / f"{case}.h5"
    group = _h5_channel(path)
    build(group)
    group.file.close()
    with pytest.raises(UserError) as info:
        read_time_series(path)
    message = str(info.value)
    assert message.startswith(f"{path}: /channels/acceleration/data "), message
    assert words in message and "\n" not in message, message


def test_hdf5_numeric_data_of_any_width_still_reads(tmp_path: Path) -> None:
    for dtype in (np.int16, np.uint8, np.float16, np.float32):
        path = tmp_path / f"{np.dtype(dtype).name}.h5"
        group = _h5_channel(path)
        group.create_dataset("data", data=np.arange(5, dtype=dtype))
        group.file.close()
        np.testing.assert_array_equal(read_time_series(path).channel("acceleration"),
                                      np.arange(5.0))


@pytest.mark.parametrize(("fs", "words"), [
    (True, "boolean"),
    (np.array([True]), "boolean"),
    ("5000", "string"),
    (np.bytes_(b"5000"), "string"),
    (np.array([b"5000"]), "string"),
    (np.array([5000.0, 5000.0]), "not a number"),
    (5000 + 1j, "not a number"),
])
def test_hdf5_fs_that_is_a_boolean_or_a_string_is_refused(tmp_path: Path, fs, words) -> None:
    # neither True as 1 Hz nor '5000' as 5000 Hz
    path = tmp_path / "fs.h5"
    group = _h5_channel(path, fs=fs)
    group.create_dataset("data", data=np.zeros(10))
    group.file.close()
    with pytest.raises(UserError, match=rf"fs\.h5: /channels/acceleration: attribute 'fs' .*"
                                        rf"{words}"):
        read_time_series(path)


@pytest.mark.parametrize("fs", [5000.0, np.int32(5000), np.uint16(5000), np.array([5000.0]),
                                np.array([[5000]])])
def test_hdf5_fs_as_a_number_or_one_element_array_reads(tmp_path: Path, fs) -> None:
    path = tmp_path / "fs.h5"
    group = _h5_channel(path, fs=fs)
    group.create_dataset("data", data=np.zeros(10))
    group.attrs["unit_str"] = np.bytes_(b"m/s^2")  # a bytes unit string is fine
    group.file.close()
    series = read_time_series(path)
    assert series.fs_hz == 5000.0 and series.units["acceleration"] == "m/s^2"


def test_hdf5_error_messages_are_cut_to_their_first_line(tmp_path: Path, monkeypatch) -> None:
    path = tmp_path / "x.h5"
    _write_h5(path, {"a": 100.0}, {"a": 5})

    def fail(*args, **kwargs):
        raise OSError("Unable to synchronously open file (bad superblock)\n  more\n  detail")

    monkeypatch.setattr(h5py, "File", fail)
    with pytest.raises(UserError) as info:
        read_time_series(path)
    assert str(info.value) == (f"{path}: not a readable HDF5 file (Unable to synchronously "
                               "open file (bad superblock))")


def test_an_implausible_sample_rate_is_refused(tmp_path: Path) -> None:
    # 1e12 Hz is refused before the chain sizes its buffers by the rate (a MemoryError)
    from highrate.io.readers import MAX_SAMPLE_RATE_HZ

    assert MAX_SAMPLE_RATE_HZ == 1e7
    implausible = r"sample rate 1e\+12 Hz is implausible for a vibration recording \(above 10 MHz\)"
    csv_path = tmp_path / "n.csv"
    csv_path.write_text("acceleration\n1.0\n2.0\n3.0\n")
    with pytest.raises(UserError, match=rf"^{re.escape(str(csv_path))}: {implausible}$"):
        read_time_series(csv_path, fs_hz=1e12)
    assert read_time_series(csv_path, fs_hz=1e7).fs_hz == 1e7  # the bound itself is accepted
    timed = tmp_path / "t.csv"
    timed.write_text("time,acceleration\n0,1\n1e-12,2\n2e-12,3\n")
    with pytest.raises(UserError, match=rf"t\.csv: column 'time': {implausible}"):
        read_time_series(timed)
    text = tmp_path / "d.txt"
    text.write_text(_dropbear_text(rate_in_header="1e12"))
    with pytest.raises(UserError, match=rf"d\.txt: line 4: {implausible}"):
        read_time_series(text)
    h5 = tmp_path / "h.h5"
    _write_h5(h5, {"acceleration": 1e12}, {"acceleration": 5})
    with pytest.raises(UserError, match=rf"h\.h5: /channels/acceleration: {implausible}"):
        read_time_series(h5)
    nofs = tmp_path / "nofs.h5"
    with h5py.File(nofs, "w") as f:
        f.create_group("channels/a").create_dataset("data", data=np.zeros(3))
    with pytest.raises(UserError, match=rf"nofs\.h5: --fs: {implausible}"):
        read_time_series(nofs, fs_hz=1e12)


def _read_through_a_pipe(content: bytes, **kwargs) -> TimeSeries:
    """`read_time_series` of /dev/fd/N, the read end of a pipe another thread writes into (what
    `highrate estimate <(cat f)` or `cat f | highrate estimate /dev/stdin` see)."""
    import threading

    read_end, write_end = os.pipe()

    def write() -> None:
        with os.fdopen(write_end, "wb") as handle:
            try:
                handle.write(content)
            except BrokenPipeError:
                pass

    writer = threading.Thread(target=write, daemon=True)
    writer.start()
    try:
        return read_time_series(f"/dev/fd/{read_end}", **kwargs)
    finally:
        os.close(read_end)
        writer.join(timeout=10)


@pytest.mark.skipif(not Path("/dev/fd").is_dir(), reason="needs /dev/fd")
def test_a_recording_on_a_pipe_reads_like_the_file(tmp_path: Path) -> None:
    # detecting the format must not consume the pipe (the reader would then find it empty)
    text = _dropbear_text(n=3000).encode()  # larger than a pipe's buffer
    expected = read_time_series(_write(tmp_path / "t.txt", text))
    csv_text = b"time,acceleration\n0,1\n0.001,2\n0.002,3\n"
    h5 = tmp_path / "ts.h5"
    _write_h5(h5, {"acceleration": 100.0}, {"acceleration": 7})
    cases = {
        "dropbear": (text, expected.channel("Low G Accel")),
        "gzip": (gzip.compress(text), expected.channel("Low G Accel")),
        "csv": (csv_text, np.array([1.0, 2.0, 3.0])),
        "hdf5": (h5.read_bytes(), np.linspace(0, 1, 7)),
    }
    for name, (content, values) in cases.items():
        series = _read_through_a_pipe(content)
        channel = "acceleration" if name in ("csv", "hdf5") else "Low G Accel"
        np.testing.assert_array_equal(series.channel(channel), values, err_msg=name)
        assert series.source.startswith("/dev/fd/"), name
    with pytest.raises(UserError, match=r"^/dev/fd/\d+: line 3 is not numeric"):
        _read_through_a_pipe(b"time,acceleration\n0,1\n0.001,x\n")


def _write(path: Path, content: bytes) -> Path:
    path.write_bytes(content)
    return path


def test_only_what_is_held_whole_is_refused_beyond_the_memory_limit(
        tmp_path: Path, monkeypatch) -> None:
    # Against a limit that stands for half of a very small machine: blocks stream a file of
    # any length, plain, gzip (however far it inflates) or HDF5; the channels read whole are
    # refused, before reading when their length is known (HDF5), else once they reach it; an
    # HDF5 file on a pipe is held whole too (HDF5 seeks); an endless pipe of zeros is binary.
    import highrate.io.readers.raw as raw
    from highrate.io.readers import open_time_series

    limit = 20_000
    monkeypatch.setattr(raw, "memory_limit_bytes", lambda: limit)
    monkeypatch.setattr(raw, "STREAM_CHUNK", 4096)
    small = _write(tmp_path / "small.txt", _dropbear_text(n=50).encode())
    assert read_time_series(small).samples == 50  # below the limit: read as ever

    large = _write(tmp_path / "large.txt", _dropbear_text(n=3000).encode())
    bomb = _write(tmp_path / "bomb.csv.gz", gzip.compress(
        b"time,a\n" + b"".join(b"%d,0\n" % i for i in range(30_000))))
    h5 = tmp_path / "long.h5"
    _write_h5(h5, {"acceleration": 100.0}, {"acceleration": 3000})
    for path, samples in ((large, 3000), (bomb, 30_000), (h5, 3000)):
        assert path.stat().st_size < 10 * limit
        with open_time_series(path) as source:
            assert sum(len(b[source.channels[0]]) for b in source.blocks(size=256)) == samples
    for path in (large, bomb):
        with pytest.raises(UserError, match=rf"{path.name}: its channels take \d+ bytes \(read so "
                                            r"far\) as floats, more than 20000 bytes, half of "
                                            r"this machine's memory: read it in blocks"):
            read_time_series(path)
    with pytest.raises(UserError, match=r"long\.h5: its channels take 24000 bytes as floats, "
                                        r"more than 20000 bytes"):
        read_time_series(h5)
    if Path("/dev/fd").is_dir():
        _write_h5(h5, {"acceleration": 100.0}, {"acceleration": 1000})
        with pytest.raises(UserError, match=r"/dev/fd/\d+: the pipe delivered more than 10000 "
                                            r"bytes, a quarter of this machine's memory \(an "
                                            r"HDF5 file on a pipe is held whole"):
            _read_through_a_pipe(h5.read_bytes())
    if Path("/dev/zero").exists():
        with pytest.raises(UserError, match=r"^/dev/zero: not a recording .*: it is binary$"):
            read_time_series("/dev/zero")


def test_a_directory_is_one_line(tmp_path: Path) -> None:
    # one line, not a bare IsADirectoryError (which the CLI would catch and a script not)
    with pytest.raises(UserError, match=r": is a directory, not a time-series file"):
        read_time_series(tmp_path)


def test_a_rate_on_the_dataset_instead_of_the_group_is_named(tmp_path: Path) -> None:
    path = tmp_path / "on_data.h5"
    with h5py.File(path, "w") as f:
        data = f.create_group("channels/acceleration").create_dataset("data", data=np.zeros(4))
        data.attrs["fs"] = 100.0
    with pytest.raises(UserError, match=r"no attribute 'fs' \(sample rate\) \(/channels/"
                                        r"acceleration/data has one: the layout keeps 'fs'"):
        read_time_series(path)


@pytest.mark.parametrize("header", ["time_s", "time [s]", "t"])
def test_a_time_column_is_named_as_its_header_writes_it(tmp_path: Path, header) -> None:
    path = tmp_path / "r.csv"
    path.write_text(f"{header},acceleration\n0,0.1\n0.0002,0.2\n0.0004,0.3\n")
    with pytest.raises(UserError, match=rf"column '{re.escape(header)}' says 5000 Hz"):
        read_time_series(path, fs_hz=1000.0)
