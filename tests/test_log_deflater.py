"""`LogDeflater` (invqp/sim/result.py): log columns deflated while a run fills them make
the same log.npz arrays, are used only while they still hold the data, and a run saved
from `simulate(deflate_log=True)` reads back as the run without it."""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import pytest

from invqp.scene.loader import load_scene
from invqp.sim.result import DEFLATE_AHEAD_BYTES, LogDeflater, Result
from invqp.sim.runner import simulate

ROOT = Path(__file__).resolve().parents[1]


def _log(n: int = 30_000) -> dict[str, np.ndarray]:
    """Columns above and below DEFLATE_AHEAD_BYTES, compressible and not."""
    rng = np.random.default_rng(5)
    return {
        "t": np.arange(n) * 0.002,  # small: deflated at save
        "h": np.repeat(rng.normal(size=(n // 100, 8)), 100, axis=0),  # large, compressible
        "slack": np.zeros((n, 8)),  # large, compressible
        "active": np.zeros((n, 40), bool),  # large bool
        "noisy": rng.normal(size=(n, 8)),  # large, stored
    }


def _deflate(log: dict[str, np.ndarray], rows: int, step: int = 777) -> dict:
    deflater = LogDeflater(log)
    for stop in range(0, rows, step):
        deflater.rows(stop)
    return deflater.finish(rows)


def _members(path: Path) -> dict[str, zipfile.ZipInfo]:
    with zipfile.ZipFile(path) as z:
        assert z.testzip() is None  # every member's CRC checks
        return {i.filename: i for i in z.infolist()}


def test_deflated_ahead_columns_save_the_same_arrays(tmp_path: Path) -> None:
    """The large columns are deflated ahead (not the small one), and the log.npz saved
    with them holds the same arrays, deflated and stored as without them, with CRCs that
    check."""
    log = _log()
    assert log["h"].nbytes >= DEFLATE_AHEAD_BYTES > log["t"].nbytes
    deflated = _deflate(log, 30_000)
    assert set(deflated) == {"h", "slack", "active", "noisy"}
    ahead = Result("s", "augmented", {"scene": "s"}, log, deflated=deflated).save(tmp_path / "a")
    plain = Result("s", "augmented", {"scene": "s"}, log).save(tmp_path / "b")
    a, b = _members(ahead / "log.npz"), _members(plain / "log.npz")
    assert {k: v.compress_type for k, v in a.items()} == {k: v.compress_type for k, v in b.items()}
    assert a["noisy.npy"].compress_type == zipfile.ZIP_STORED
    assert a["h.npy"].compress_type == zipfile.ZIP_DEFLATED
    back = Result.load(ahead)
    for key, value in log.items():
        assert back.log[key].dtype == value.dtype and np.array_equal(back.log[key], value)


def test_a_column_changed_after_its_deflation_is_deflated_again(tmp_path: Path) -> None:
    """A column changed after it was deflated ahead is saved as it is now (its stream no
    longer holds it: CRC-32 differs), the others from their streams."""
    log = _log()
    deflated = _deflate(log, 30_000)
    log["h"][12_345, 3] = 42.0
    out = Result("s", "augmented", {"scene": "s"}, log, deflated=deflated).save(tmp_path / "c")
    _members(out / "log.npz")
    back = Result.load(out)
    assert back.log["h"][12_345, 3] == 42.0
    assert np.array_equal(back.log["h"], log["h"])


def test_a_run_that_filled_fewer_rows_gets_no_streams() -> None:
    """`finish` with fewer rows than the columns hold (a run that diverged) returns no
    stream, and the thread has ended."""
    deflater = LogDeflater(_log())
    deflater.rows(1000)
    assert deflater.finish(2000) == {}
    assert deflater._thread is None


def test_a_saved_run_is_the_same_with_deflate_log(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """multi_obstacle_lwr4 (1 s, columns of 64 KB and more deflated ahead) saved from
    simulate(deflate_log=True) has streams for its large columns and reads back with every
    log array equal to the run's without them (but the step times)."""
    monkeypatch.setattr("invqp.sim.result.DEFLATE_AHEAD_BYTES", 1 << 16)
    scene = load_scene(ROOT / "scenes/multi_obstacle_lwr4.toml")
    with_streams = simulate(scene, progress=False, duration=1.0, deflate_log=True)
    without = simulate(scene, progress=False, duration=1.0)
    assert {"h", "h_true", "phi", "slack"} <= set(with_streams.deflated)
    assert without.deflated == {}
    back = Result.load(with_streams.save(tmp_path / "run"))
    _members(tmp_path / "run" / "log.npz")
    for key, value in without.log.items():
        if key != "cycle_time_s":
            assert np.array_equal(back.log[key], value), key


def test_the_member_holds_the_stream_deflated_ahead(tmp_path: Path) -> None:
    """A column's member is its stream deflated ahead, not deflated again: a stream made
    at zlib level 9 (smaller than the save's level 1) is the member, which reads back."""
    import zlib

    from invqp.sim.result import Deflated, _npy_header

    log = _log()
    data = _npy_header(log["h"]) + log["h"].tobytes()
    compressor = zlib.compressobj(9, zlib.DEFLATED, -15)
    stream = compressor.compress(data) + compressor.flush()
    level1 = zlib.compressobj(1, zlib.DEFLATED, -15)
    assert len(stream) < len(level1.compress(data) + level1.flush())
    deflated = {"h": Deflated(stream, zlib.crc32(data), len(data))}
    out = Result("s", "augmented", {}, log, deflated=deflated).save(tmp_path / "d")
    assert _members(out / "log.npz")["h.npy"].compress_size == len(stream)
    assert np.array_equal(Result.load(out).log["h"], log["h"])
