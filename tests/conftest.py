"""Shared test fixtures."""

from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
from collections.abc import Callable, Iterator
from contextlib import ExitStack
from importlib import resources
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
#: The full DROPBEAR data set (four trials) outside the repository; absent on CI. A checkout
#: elsewhere points at it with HIGHRATE_SHARED_DATA.
SHARED_DATA = Path(os.environ.get("HIGHRATE_SHARED_DATA",
                                  REPO.parent / "shared" / "data" / "dropbear-ds8"))
#: Source folders of the compiled (numba) functions.
COMPILED_SOURCES = (REPO / "estimator", REPO / "highrate" / "simulation")


def numba_cache_folder() -> Path:
    """A numba cache folder named by a digest of every compiled function's source.

    numba checks a cached function against its own file only, and the chain's kernels
    (`estimator.chain`) inline functions of other files (`estimator.kernels`,
    `estimator.tracking`, the conditioner's kernel): after an edit of one of those, the default
    cache would load the kernel compiled from the old source. A folder per digest compiles
    anew whenever any of them changes.
    """
    digest = hashlib.sha256()
    for folder in COMPILED_SOURCES:
        for path in sorted(folder.rglob("*.py")):
            digest.update(path.relative_to(REPO).as_posix().encode())
            digest.update(path.read_bytes())
    return Path(tempfile.gettempdir()) / f"highrate-numba-{digest.hexdigest()[:16]}"


def pytest_configure(config: pytest.Config) -> None:
    """The tests' per-user cache (`highrate_common.cache`) is a folder of this session's own,
    removed at its end: the tests neither read nor fill the user's cache, and subprocesses
    inherit the folder. Compiled kernels are cached in `numba_cache_folder` (unless
    NUMBA_CACHE_DIR is set), which subprocesses inherit too; numba is not imported yet here,
    and it reads the variable when it is."""
    folder = tempfile.mkdtemp(prefix="highrate-test-cache-")
    config.stash[_CACHE_FOLDER] = folder
    os.environ["HIGHRATE_CACHE_DIR"] = folder
    os.environ.setdefault("NUMBA_CACHE_DIR", str(numba_cache_folder()))


def pytest_unconfigure(config: pytest.Config) -> None:
    folder = config.stash.get(_CACHE_FOLDER, None)
    if folder is not None:
        shutil.rmtree(folder, ignore_errors=True)


_CACHE_FOLDER = pytest.StashKey[str]()

#: The two trials the package ships (gzipped, byte-identical to the data set's files).
SHIPPED_RECORDINGS = ("steps10_test0", "randdwell_set0_test0")


def shipped_recording_resource(name: str):
    """The packaged ``highrate/data/dropbear-ds8/NAME.txt.gz`` (an importlib Traversable)."""
    if name not in SHIPPED_RECORDINGS:
        raise ValueError(
            f"{name!r} is not shipped with the package (shipped: {', '.join(SHIPPED_RECORDINGS)})"
        )
    return resources.files("highrate") / "data" / "dropbear-ds8" / f"{name}.txt.gz"


@pytest.fixture(scope="session")
def shipped_recording() -> Iterator[Callable[[str], Path]]:
    """``shipped_recording("steps10_test0")``: a file path to a recording the package ships.

    The readers take gzip, so tests read the packaged copy directly; these run everywhere,
    unlike the ``SHARED_DATA`` copies (which CI does not have).
    """
    with ExitStack() as stack:
        paths: dict[str, Path] = {}

        def get(name: str) -> Path:
            if name not in paths:
                resource = shipped_recording_resource(name)
                paths[name] = stack.enter_context(resources.as_file(resource))
                assert paths[name].is_file(), f"shipped recording missing: {resource}"
            return paths[name]

        yield get


def write_excerpt(source: Path, target: Path, samples: int) -> Path:
    """The first `samples` rows of a gzipped DROPBEAR recording (its 9 header lines kept)."""
    import gzip

    with gzip.open(source, "rt") as handle:
        lines = [next(handle) for _ in range(9 + samples)]
    with gzip.open(target, "wt") as handle:
        handle.writelines(lines)
    return target

STEEL_BEAM_TOML = """
name = "test-beam"
[beam]
length_m = 1.0
width_m = 0.05
thickness_m = 0.005
youngs_modulus_pa = 200e9
density_kg_m3 = 7850
[sensor]
position_m = 0.3
[mesh]
elements = 100
"""


@pytest.fixture
def steel_rig():
    """A 1 m steel strip, 50 x 5 mm, no tip mass, sensor at 0.3 m, 100 elements."""
    from fem import rig_from_toml

    return rig_from_toml(STEEL_BEAM_TOML, source="test-beam.toml")
