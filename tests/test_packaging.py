"""The built wheel carries every package and data file of the source tree (an install from it,
not only the editable one, has the command line and the bundled tracks)."""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("tracks", "arena", "agents", "tournaments")


def test_the_wheel_holds_every_package_and_data_file(tmp_path: Path) -> None:
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation",
         "-w", str(tmp_path), str(ROOT)],
        check=True, capture_output=True, timeout=300,
    )
    (wheel,) = tmp_path.glob("racearena-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    expected = {
        str(path.relative_to(ROOT))
        for top in PACKAGES
        for pattern in ("**/*.py", "**/data/*.yaml", "**/py.typed")
        for path in (ROOT / top).glob(pattern)
        if "__pycache__" not in path.parts
    }
    assert any(n.startswith("tournaments/commands/") for n in expected)
    assert expected <= names, sorted(expected - names)[:5]
