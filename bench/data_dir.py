"""Where the bench scripts find the DROPBEAR recordings: ``HIGHRATE_SHARED_DATA``, else the
checkout's ``../shared/data/dropbear-ds8`` (as the tests do, tests/conftest.py)."""

from __future__ import annotations

import os
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def shared_data_dir() -> Path:
    """The folder of the four DROPBEAR Dataset-8 recordings the benches score."""
    return Path(os.environ.get("HIGHRATE_SHARED_DATA",
                               ROOT.parent / "shared" / "data" / "dropbear-ds8"))
