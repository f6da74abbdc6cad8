"""Readers for recorded time series: DROPBEAR text files, CSV files and HDF5 (SEP005 keys).

`open_time_series` opens a recording to be read in blocks (`RecordingSource.blocks`): only its
head is read on opening, and memory stays flat however long the file is. `read_time_series`
reads all of it into a :class:`TimeSeries`: uniformly sampled channels, one sample rate, a unit
per channel and the path it came from. Bad input raises :class:`highrate.errors.UserError` with
one line that names the file and, where it helps, the line, the column or the object.

Missing samples: a CSV cell that is empty or reads ``nan`` and a NaN in an HDF5 channel come
through as NaN (the conditioner and the estimator skip non-finite samples, count them and
recover); a time value must never be missing, and DROPBEAR text files must be all finite.

One module per job: `formats` (detection, `open_time_series`, `read_time_series`), `source`
(`RecordingSource`: blocks, the whole), `raw` (a file's head, the memory limit), `byte_stream`
(bytes in chunks: gzip, UTF-16, pipes), `line_stream` (text cut at line ends), `text_parse`
(numbers of text lines), `text_body` (a file's data lines, block after block), `text_source`
(passes over a text file: time checks, re-reads), `dropbear`, `csv_text`, `hdf5`
(objects reached within the file only, by `highrate_common.hdf5_safe`), `checks` (rates,
time columns), `series` (`TimeSeries`), `volts` (volts -> SI).
"""

from highrate.io.readers.checks import MAX_SAMPLE_RATE_HZ
from highrate.io.readers.formats import (
    detect_format,
    open_time_series,
    read_csv,
    read_dropbear,
    read_hdf5,
    read_time_series,
)
from highrate.io.readers.raw import memory_limit_bytes
from highrate.io.readers.series import TimeSeries
from highrate.io.readers.source import RecordingSource
from highrate.io.readers.volts import (
    acceleration_from_volts,
    position_from_volts,
)

__all__ = [
    "TimeSeries",
    "RecordingSource",
    "open_time_series",
    "read_time_series",
    "read_dropbear",
    "read_csv",
    "read_hdf5",
    "detect_format",
    "acceleration_from_volts",
    "position_from_volts",
    "memory_limit_bytes",
    "MAX_SAMPLE_RATE_HZ",
]
