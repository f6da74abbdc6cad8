"""Every ```python block in docs/**/*.md runs (blocks of one page share a namespace, in order).

Study notes (docs/study/) are dated records, not instructions, and are left out. Each page runs
in a fresh interpreter in a temporary folder, so its examples write their files there.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

DOCS = Path(__file__).resolve().parents[1] / "docs"
BLOCK = re.compile(r"^```python\n(.*?)^```", re.MULTILINE | re.DOTALL)
TOML = re.compile(r"^```toml\n(.*?)^```", re.MULTILINE | re.DOTALL)
EXCLUDED = ("study", "_build")


def _pages() -> list[Path]:
    return sorted(p for p in DOCS.rglob("*.md")
                  if not set(p.relative_to(DOCS).parts[:-1]) & set(EXCLUDED)
                  and BLOCK.search(p.read_text(encoding="utf-8")))


PAGES = _pages()


def test_there_are_runnable_pages():
    names = {p.relative_to(DOCS).as_posix() for p in PAGES}
    assert {"getting-started.md", "howto/new-rig.md", "howto/live.md"} <= names


@pytest.mark.slow
@pytest.mark.parametrize("page", PAGES, ids=[p.relative_to(DOCS).as_posix() for p in PAGES])
def test_page_examples_run(page, tmp_path):
    code = "\n".join(BLOCK.findall(page.read_text(encoding="utf-8")))
    proc = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=300,
        env={**os.environ, "MPLBACKEND": "Agg"},
    )
    assert proc.returncode == 0, f"{page.name} example failed:\n{proc.stdout}\n{proc.stderr}"


def test_rig_file_example_is_a_valid_rig():
    from fem import rig_from_toml

    page = DOCS / "reference" / "rig-file.md"
    (example,) = TOML.findall(page.read_text(encoding="utf-8"))
    rig = rig_from_toml(example, source=str(page))
    assert rig.name == "my-beam" and rig.pin.range_m == (0.05, 0.20)


def test_settings_examples_are_valid_settings():
    """Every ```toml block of the settings how-to and reference reads as a --config file."""
    from estimator.conditioning.settings import ConditioningSettings
    from estimator.presets import settings_from_layers

    for name in ("howto/settings.md", "reference/settings.md"):
        page = DOCS / name
        for block in TOML.findall(page.read_text(encoding="utf-8")):
            document = tomllib.loads(block)
            settings_from_layers([(document.get("estimator", {}), name)])
            ConditioningSettings.from_mapping(document.get("conditioning", {}), name)
