"""What every room of highrate shares: the base class of its errors, the atomic file writers and
the reading of HDF5 files without leaving them (`hdf5_safe`).

It imports nothing of the other packages (and nothing heavy at import time), so that `fem`,
`reduction`, `maps`, `estimator` and `highrate` may all build on it.
"""

from highrate_common.errors import HighrateError

__all__ = ["HighrateError"]
