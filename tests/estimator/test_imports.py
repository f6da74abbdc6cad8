"""The estimator package's import-time dependencies (architecture.md)."""

from __future__ import annotations

import subprocess
import sys


def test_import_pulls_in_neither_fem_nor_matplotlib():
    code = ("import sys, estimator, estimator.stacks, estimator.reference; "
            "names = ('fem', 'matplotlib', 'h5py', 'highrate'); "
            "print(sorted(m for m in names if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
