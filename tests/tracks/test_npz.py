"""The careful .npz reader: what numpy writes reads back; pickles, strangers and declared
sizes that the archive cannot hold are refused before any memory is taken."""

from __future__ import annotations

import os
import struct
import zipfile
from pathlib import Path

import numpy as np
import pytest

from tracks.npz import read_npz


def test_what_numpy_writes_reads_back(tmp_path: Path) -> None:
    arrays = {"a": np.arange(12.0).reshape(3, 4), "s": np.asarray("text"), "z": np.zeros(10**6)}
    np.savez_compressed(tmp_path / "c.npz", **arrays)  # type: ignore[arg-type]
    np.savez(tmp_path / "p.npz", **arrays)  # type: ignore[arg-type]
    for name in ("c.npz", "p.npz"):
        got = read_npz(tmp_path / name)
        assert set(got) == set(arrays)
        for key, value in arrays.items():
            np.testing.assert_array_equal(got[key], value)


def test_pickles_strangers_and_impossible_sizes_are_refused(tmp_path: Path) -> None:
    np.savez(tmp_path / "obj.npz", o=np.array([{"a": 1}], dtype=object))
    with pytest.raises(ValueError, match=r"member o\.npy holds Python objects"):
        read_npz(tmp_path / "obj.npz")
    with zipfile.ZipFile(tmp_path / "other.npz", "w") as z:
        z.writestr("notes.txt", "hello")
    with pytest.raises(ValueError, match=r"member 'notes\.txt' is not an array"):
        read_npz(tmp_path / "other.npz")
    # A stored member whose directory entry claims a gigabyte: a zip bomb, or damage.
    np.savez(tmp_path / "bomb.npz", a=np.zeros(8))
    data = bytearray((tmp_path / "bomb.npz").read_bytes())
    central = data.index(b"PK\x01\x02")
    data[central + 24 : central + 28] = struct.pack("<I", 10**9)  # uncompressed size
    (tmp_path / "bomb.npz").write_bytes(bytes(data))
    with pytest.raises(ValueError, match=r"member a\.npy is damaged: 1000000000 bytes cannot"):
        read_npz(tmp_path / "bomb.npz")
    # An empty array whose other dimension is beyond int64: no bytes, but numpy overflows.
    with zipfile.ZipFile(tmp_path / "wide.npz", "w") as z, z.open("a.npy", "w") as f:
        np.lib.format.write_array_header_1_0(
            f, {"descr": "<f8", "fortran_order": False, "shape": (0, 2**64)})
    with pytest.raises(ValueError, match=r"not an \.npz archive, or a damaged one"):
        read_npz(tmp_path / "wide.npz")
    if hasattr(os, "mkfifo"):  # opening a pipe nobody writes to would wait for ever
        os.mkfifo(tmp_path / "pipe.npz")
        with pytest.raises(ValueError, match="is a named pipe, not a regular file"):
            read_npz(tmp_path / "pipe.npz")
    np.savez(tmp_path / "big.npz", a=np.zeros(1000))
    with pytest.raises(ValueError, match="its arrays hold more than 100 bytes"):
        read_npz(tmp_path / "big.npz", max_bytes=100)
