"""How the per-sample loops are compiled: the options every numba kernel of the chain shares.

`KERNEL` is ``cache=True`` (compiled once per machine, then loaded from disk) and ``_nrt=False``:
no reference counting by numba's runtime (NRT). The kernels allocate nothing; every array they
touch belongs to their caller for the whole call. With reference counting, numba increments
and decrements an atomic counter for each array argument of every call and for each view
(``vecs[V_THETA]``) it makes, which costs more than a sample's arithmetic
(docs/study/2026-12-speed-and-memory.md). Without NRT, a kernel that allocated an array would
not compile (a typing error), so the option also holds the kernels to their promise.

``_nrt`` is numba's own switch for its runtime, an option of `numba.njit` (numba >= 0.59, the
version the package requires; `tests/estimator/test_compiled.py` checks that it takes effect).

numba checks a cached function against its own source file only, and the chain's kernels
(`estimator.chain`) inline functions of other files. The test suite therefore caches in a
folder named by a digest of every compiled source (`tests/conftest.py`); any other run from a
checkout whose kernels were edited needs the ``*.nbi`` / ``*.nbc`` files under ``__pycache__``
removed, or ``NUMBA_CACHE_DIR`` set to a fresh folder.
"""

from __future__ import annotations

#: Options of every compiled per-sample function (module notes): ``njit(**KERNEL)``.
KERNEL: dict[str, bool] = {"cache": True, "_nrt": False}
