"""Units found in recordings: converted to SI when known, refused when not, noted when absent."""

from __future__ import annotations

import numpy as np
import pytest

from fem.rig import InstrumentationSpec
from highrate.errors import UserError
from highrate.io.readers import read_time_series
from highrate.io.recording import signals_from_series
from highrate.io.timeseries import write_time_series
from highrate.io.units import G_N, si_factor

DS8 = InstrumentationSpec(accelerometer_v_per_m_s2=0.2039432, position_m_per_v=0.05626,
                          position_offset_m=-0.01078)


def _csv(tmp_path, header: str, columns: list[np.ndarray]) -> str:
    path = tmp_path / "r.csv"
    rows = zip(*(c.tolist() for c in columns), strict=True)
    path.write_text(header + "\n" + "\n".join(",".join(repr(v) for v in r) for r in rows) + "\n")
    return str(path)


def test_time_in_milliseconds_gives_the_true_rate(tmp_path):
    t_ms = np.arange(100) * 0.2  # 5 kHz written in ms
    path = _csv(tmp_path, "time [ms],acceleration [m/s^2]", [t_ms, np.zeros(100)])
    assert read_time_series(path).fs_hz == pytest.approx(5000.0)


def test_acceleration_in_g_is_converted_and_noted(tmp_path):
    a_g = np.linspace(-1.0, 1.0, 50)
    path = _csv(tmp_path, "time,acceleration [g]", [np.arange(50) / 5000.0, a_g])
    signals = signals_from_series(read_time_series(path), DS8)
    np.testing.assert_allclose(signals.acceleration_m_s2, a_g * 9.80665, rtol=1e-15)
    assert any("g -> m/s^2" in note for note in signals.notes)


def test_hdf5_unit_strings_are_honoured(tmp_path):
    n = 64
    path = write_time_series(tmp_path / "s.h5", {"acceleration": np.ones(n),
                                                 "pin_position": np.full(n, 120.0)},
                             5000.0, {"acceleration": "g", "pin_position": "mm"})
    signals = signals_from_series(read_time_series(path), DS8)
    assert signals.acceleration_m_s2[0] == pytest.approx(G_N)
    assert signals.true_position_m[0] == pytest.approx(0.120)


def test_unknown_unit_is_refused_naming_the_channel(tmp_path):
    path = _csv(tmp_path, "time,acceleration [furlong/fortnight^2]",
                [np.arange(10) / 5000.0, np.zeros(10)])
    with pytest.raises(UserError, match=r"channel 'acceleration': unit 'furlong/fortnight\^2'"):
        signals_from_series(read_time_series(path), DS8)
    path = _csv(tmp_path, "time [days],acceleration", [np.arange(10.0), np.zeros(10)])
    with pytest.raises(UserError,
                       match=r"column 'time \[days\]': unit 'days' is not a unit of time"):
        read_time_series(path)


def test_unitless_channels_are_noted_and_pinloc_is_volts(tmp_path):
    volts = np.full(20, 1.5)
    path = _csv(tmp_path, "time,acceleration,PinLoc", [np.arange(20) / 5000.0, np.zeros(20), volts])
    signals = signals_from_series(read_time_series(path), DS8)
    assert "'acceleration' has no unit: read as m/s^2" in signals.notes
    assert "'PinLoc' has no unit: read as transducer volts" in signals.notes
    assert signals.true_position_m[0] == pytest.approx(1.5 * 0.05626 - 0.01078)


def test_si_factor_table():
    assert si_factor("mm/s^2", "acceleration", "x") == pytest.approx(1e-3)
    assert si_factor(" M/S**2 ", "acceleration", "x") == 1.0
    assert si_factor("", "length", "x") == 1.0
    assert si_factor("us", "time", "x") == pytest.approx(1e-6)
    with pytest.raises(UserError, match="not a unit of length"):
        si_factor("s", "length", "x")


@pytest.mark.parametrize(("unit", "factor"), [("m/s/s", 1.0), ("m s-2", 1.0), ("m/sec^2", 1.0),
                                               ("mg", 1e-3 * G_N), ("G", G_N)])
def test_common_spellings_of_acceleration(unit, factor):
    assert si_factor(unit, "acceleration", "x") == pytest.approx(factor)


def test_millivolts_use_the_calibration_times_1e_3(tmp_path):
    mv = np.full(20, 1500.0)
    path = _csv(tmp_path, "time,Low G Accel [mV],PinLoc [mV]",
                [np.arange(20) / 5000.0, mv, mv])
    signals = signals_from_series(read_time_series(path), DS8)
    assert signals.acceleration_m_s2[0] == pytest.approx(1.5 / 0.2039432)
    assert signals.true_position_m[0] == pytest.approx(1.5 * 0.05626 - 0.01078)


def test_excel_utf8_csv_with_a_byte_order_mark(tmp_path):
    path = tmp_path / "excel.csv"
    rows = "\n".join(f"{i / 5000.0!r},0.0" for i in range(10))
    path.write_bytes(b"\xef\xbb\xbf" + f"time,acceleration [m/s^2]\n{rows}\n".encode())
    series = read_time_series(path)
    assert series.fs_hz == pytest.approx(5000.0) and "acceleration" in series.channels


@pytest.mark.parametrize("encoding", ["utf-16-le", "utf-16-be"])
def test_utf16_csv_with_a_byte_order_mark_reads_like_utf8(tmp_path, encoding):
    rows = "\n".join(f"{i / 5000.0!r},{0.1 * i!r}" for i in range(10))
    text = f"time,acceleration [m/s^2]\n{rows}\n"
    bom = b"\xff\xfe" if encoding == "utf-16-le" else b"\xfe\xff"
    wide, plain = tmp_path / "wide.csv", tmp_path / "plain.csv"
    wide.write_bytes(bom + text.encode(encoding))
    plain.write_text(text)
    a, b = read_time_series(wide), read_time_series(plain)
    assert a.fs_hz == b.fs_hz and np.array_equal(a.channels["acceleration"],
                                                 b.channels["acceleration"])


def test_truncated_utf16_file_is_named(tmp_path):
    path = tmp_path / "cut.csv"
    path.write_bytes(b"\xff\xfe" + "time,a\n0.0,1.0\n".encode("utf-16-le") + b"\x00\xd8")
    with pytest.raises(UserError, match="cut.csv: UTF-16"):
        read_time_series(path)


def test_a_one_row_csv_takes_the_given_rate_and_without_one_says_why_not(tmp_path):
    path = tmp_path / "one.csv"
    path.write_text("time_s,acceleration\n0.0,1.5\n")
    with pytest.raises(UserError, match="one row only: cannot tell the sample rate"):
        read_time_series(path)
    series = read_time_series(path, fs_hz=5000.0)
    assert series.fs_hz == 5000.0 and series.channel("acceleration").tolist() == [1.5]
