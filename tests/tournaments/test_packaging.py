"""The built wheel carries every package and data file of the source tree (an install from it,
not only the editable one, has the command line and the bundled tracks)."""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("tracks", "arena", "agents", "tournaments")


def test_the_wheel_holds_every_package_and_data_file(tmp_path: Path) -> None:
    # Built from a copy, so that the build leaves nothing in the source tree.
    source = tmp_path / "source"
    source.mkdir()
    for name in ("pyproject.toml", "README.md", *PACKAGES):
        path = ROOT / name
        if path.is_dir():
            shutil.copytree(path, source / name, ignore=shutil.ignore_patterns("__pycache__"))
        else:
            shutil.copy2(path, source / name)
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation",
         "-w", str(tmp_path / "dist"), str(source)],
        check=True, capture_output=True, timeout=300,
    )
    (wheel,) = (tmp_path / "dist").glob("racearena-*.whl")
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
