"""The record of one simulated run: metrics and time series, saved and loaded as files.

Plotting is not done here: `invqp.sim.plots.plot_run(result, out)` draws a saved or loaded
run (the `invqp` command calls it), so a run and its files need neither the plots module
nor matplotlib.
"""

from __future__ import annotations

import io
import json
import queue
import threading
import time
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from invqp.exceptions import InvalidInput
from invqp.sim.metrics import STATUSES

METRICS_FILE = "metrics.json"
LOG_FILE = "log.npz"
#: the keys of log.npz that are not time series of the log
ROW_NAMES_KEY = "row_names"
DISTANCE_COLUMNS_KEY = "distance_columns"
#: the names of the codes of the log's "status" (invqp.sim.metrics.STATUSES)
STATUS_NAMES_KEY = "status_names"
#: each constraint's name, the unit of its h and its columns (Result.constraints)
CONSTRAINT_NAMES_KEY = "constraint_names"
CONSTRAINT_UNITS_KEY = "constraint_units"
CONSTRAINT_SIZES_KEY = "constraint_sizes"
#: the unit said of a constraint whose unit is not known
UNKNOWN_UNIT = "its unit"
#: zlib level of log.npz: 1 deflates a log to the size of the default level (6) within
#: 1 %, in two thirds of the time (its float columns hardly compress at any level)
NPZ_COMPRESSLEVEL = 1
#: a member of log.npz is deflated when NPZ_SAMPLE bytes of its data deflate to at most
#: NPZ_DEFLATE_BELOW of their size, else stored: flags, statuses, slacks and other
#: near-constant columns shrink 5–1000×, states, torques and forces by 0–25 % at most of
#: the write's time (paper_lwr4: 0.15 → 0.03 s, the file 4.5 → 6.9 MB; multi_obstacle_lwr4,
#: whose h deflates to 57 %: 0.25 → 0.22 s, 7.1 → 7.5 MB)
NPZ_SAMPLE, NPZ_DEFLATE_BELOW = 65536, 0.5
#: the columns of a log that `LogDeflater` deflates while the run fills them: those of at
#: least this many bytes [B] (multi_obstacle_lwr4: h, h_true, phi and slack, 3.3 MB each)
DEFLATE_AHEAD_BYTES = 1 << 20


class ConstraintRows(NamedTuple):
    """One constraint of a run: its name, the unit of its h, and its columns start:stop."""

    name: str
    unit: str
    start: int
    stop: int


@dataclass
class Result:
    """One simulated run.

    Attributes:
        scene: scene name; supervisor: "augmented", "plain" or "none".
        metrics: the figures of docs/reproduction.md (section 7).
        log: time series (t, q, dq, tau_c, tau_no, h, phi, active, F, p, target, obstacles,
            status: each cycle's `StepReport.status` as its index in `STATUSES`).
        row_names: constraint row names (columns of h, phi, active).
        distance_columns: the columns of the distance-constraint rows.
        constraints: each constraint's name, unit ("m", "rad/s", "Nm", ...) and columns,
            in the order of the rows (empty for a run saved before they were recorded:
            `constraint_rows` then groups the rows "NAME:..." by NAME).
    """

    scene: str
    supervisor: str
    metrics: dict[str, Any]
    log: dict[str, NDArray[Any]]
    row_names: list[str] = field(default_factory=list)
    distance_columns: list[int] = field(default_factory=list)
    constraints: list[ConstraintRows] = field(default_factory=list)
    #: log columns deflated ahead (`LogDeflater`): `save` writes them without deflating
    #: them again when they still hold the data deflated
    deflated: dict[str, Deflated] = field(default_factory=dict, repr=False, compare=False)

    def statuses(self) -> list[str]:
        """Each logged cycle's `StepReport.status` ("ok", "relaxed", ...) by name."""
        return [STATUSES[int(c)] for c in self.log.get("status", np.zeros(0, np.int8))]

    def constraint_rows(self) -> list[ConstraintRows]:
        """`constraints`, or for a run saved without them, the rows grouped by the name
        before their first ":" (unit "m" for distance rows, else `UNKNOWN_UNIT`)."""
        if self.constraints or not self.row_names:
            return list(self.constraints)
        out: list[ConstraintRows] = []
        distance = set(self.distance_columns)
        for j, row in enumerate(self.row_names):
            name = row.partition(":")[0]
            if out and out[-1].name == name and out[-1].stop == j:
                out[-1] = out[-1]._replace(stop=j + 1)
            else:
                out.append(ConstraintRows(name, "m" if j in distance else UNKNOWN_UNIT, j, j + 1))
        return out

    def save(self, out: str | Path) -> Path:
        """Write metrics.json and log.npz (the log, row_names, distance_columns,
        status_names and the constraints' units) into the folder `out` (made if missing);
        returns it. Plots: `invqp.sim.plots.plot_run`."""
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        (out / METRICS_FILE).write_text(json.dumps(self.metrics, indent=2) + "\n")
        arrays: dict[str, Any] = {
            ROW_NAMES_KEY: np.array(self.row_names),
            DISTANCE_COLUMNS_KEY: np.array(self.distance_columns, dtype=int),
            STATUS_NAMES_KEY: np.array(STATUSES),
            CONSTRAINT_NAMES_KEY: np.array([c.name for c in self.constraints], dtype=str),
            CONSTRAINT_UNITS_KEY: np.array([c.unit for c in self.constraints], dtype=str),
            CONSTRAINT_SIZES_KEY: np.array([c.stop - c.start for c in self.constraints], dtype=int),
            **self.log,
        }
        _save_npz(out / LOG_FILE, arrays, self.deflated)
        return out

    @classmethod
    def load(cls, folder: str | Path) -> Result:
        """The run saved by `save` into `folder` (its metrics.json and log.npz)."""
        folder = Path(folder)
        for name in (METRICS_FILE, LOG_FILE):
            if not (folder / name).is_file():
                raise InvalidInput(
                    "folder", str(folder), f"a folder of a saved run (holding {name})"
                )
        metrics = json.loads((folder / METRICS_FILE).read_text())
        with np.load(folder / LOG_FILE) as data:
            arrays = {key: data[key] for key in data.files}
        row_names = [str(s) for s in arrays.pop(ROW_NAMES_KEY, np.array([]))]
        columns = [int(c) for c in arrays.pop(DISTANCE_COLUMNS_KEY, np.array([], dtype=int))]
        arrays.pop(STATUS_NAMES_KEY, None)
        names = [str(s) for s in arrays.pop(CONSTRAINT_NAMES_KEY, np.array([]))]
        units = [str(s) for s in arrays.pop(CONSTRAINT_UNITS_KEY, np.array([]))]
        sizes = [int(c) for c in arrays.pop(CONSTRAINT_SIZES_KEY, np.array([], dtype=int))]
        stops = np.cumsum(sizes, dtype=int).tolist()
        constraints = [
            ConstraintRows(name, unit, stop - size, stop)
            for name, unit, size, stop in zip(names, units, sizes, stops, strict=True)
        ]
        return cls(
            str(metrics.get("scene", "")),
            str(metrics.get("supervisor", "")),
            metrics,
            arrays,
            row_names,
            columns,
            constraints,
        )


class Deflated(NamedTuple):
    """One .npy member (header and data) deflated ahead: its raw deflate stream (zlib level
    `NPZ_COMPRESSLEVEL`, as zipfile writes it), the CRC-32 and the size [B] of what it
    holds."""

    stream: bytes
    crc: int
    size: int


class _HeaderWritten(Exception):
    """`_npy_header`'s stop once `write_array` has written the header."""


class _HeaderOnly(io.RawIOBase):
    """A file that keeps the first write (the header) and stops `write_array` there."""

    header = b""

    def writable(self) -> bool:
        return True

    def write(self, data: Any) -> int:
        self.header = bytes(data)
        raise _HeaderWritten


def _npy_header(array: NDArray[Any]) -> bytes:
    """The header `numpy.lib.format.write_array` writes before the data of `array` (its
    first write, which this takes before it writes the data)."""
    sink = _HeaderOnly()
    try:
        np.lib.format.write_array(sink, array, allow_pickle=False)
    except _HeaderWritten:
        return sink.header
    raise AssertionError("write_array wrote no header")  # pragma: no cover


class LogDeflater:
    """Deflates the large columns of a log (`DEFLATE_AHEAD_BYTES`) in a thread while a run
    fills them: `rows(stop)` says that rows [0, stop) of every column are final (zlib
    releases the GIL: the thread runs on another core); `finish(rows)` deflates the rest
    and returns the `Deflated` members for `Result.deflated` (none unless every row was
    filled: a run that ended early keeps fewer rows). `Result.save` then writes those
    members without deflating them again (multi_obstacle_lwr4: 0.21 → 0.05 s of
    `invqp run`'s write), the same log.npz for `numpy.load`.

    Args:
        log: the run's preallocated columns (C-contiguous, first axis the cycles).
    """

    def __init__(self, log: dict[str, NDArray[Any]]) -> None:
        self._columns: dict[str, tuple[NDArray[Any], Any]] = {}
        self._header_bytes: dict[str, int] = {}
        self._crc: dict[str, int] = {}
        self._chunks: dict[str, list[bytes]] = {}
        self._done = 0
        for name, array in log.items():
            if (
                array.nbytes >= DEFLATE_AHEAD_BYTES
                and array.ndim >= 1
                and array.flags.c_contiguous
                and not array.dtype.hasobject
            ):
                header = _npy_header(array)
                compressor = zlib.compressobj(NPZ_COMPRESSLEVEL, zlib.DEFLATED, -15)
                self._columns[name] = (array, compressor)
                self._chunks[name] = [compressor.compress(header)]
                self._crc[name] = zlib.crc32(header)
                self._header_bytes[name] = len(header)
        self._queue: queue.SimpleQueue[int | None] = queue.SimpleQueue()
        self._thread: threading.Thread | None = None
        if self._columns:
            self._thread = threading.Thread(target=self._run, name="invqp-deflate", daemon=True)
            self._thread.start()

    def rows(self, stop: int) -> None:
        """Rows [0, stop) of every column are final: deflate them (in the thread)."""
        if self._thread is not None:
            self._queue.put(int(stop))

    def _run(self) -> None:
        while (stop := self._queue.get()) is not None:
            for name, (array, compressor) in self._columns.items():
                if stop > self._done:
                    data = array[self._done : stop].data.cast("B")
                    self._crc[name] = zlib.crc32(data, self._crc[name])
                    self._chunks[name].append(compressor.compress(data))
            self._done = max(self._done, stop)

    def finish(self, rows: int) -> dict[str, Deflated]:
        """The members deflated, once the thread has deflated the `rows` rows of the run
        and ended; none when `rows` is not every row of the columns."""
        if self._thread is None:
            return {}
        self._queue.put(int(rows))
        self._queue.put(None)
        self._thread.join()
        self._thread = None
        out: dict[str, Deflated] = {}
        for name, (array, compressor) in self._columns.items():
            if rows != array.shape[0]:
                return {}
            stream = b"".join([*self._chunks[name], compressor.flush()])
            size = self._header_bytes[name] + array.nbytes
            out[name] = Deflated(stream, self._crc[name], size)
        self._columns, self._chunks = {}, {}
        return out

    def cancel(self) -> None:
        """End the thread without a result (the run failed)."""
        if self._thread is not None:
            self._queue.put(None)
            self._thread.join()
            self._thread = None


class _Deflated:
    """A zipfile compressor that gives a stream deflated ahead instead of deflating."""

    def __init__(self, stream: bytes) -> None:
        self._stream = stream

    def compress(self, data: object) -> bytes:
        stream, self._stream = self._stream, b""
        return stream

    def flush(self) -> bytes:
        return b""


def _deflated_ahead(array: NDArray[Any], deflated: Deflated | None) -> Deflated | None:
    """`deflated` when it holds `array` as it is now (its header and data: the same size
    and CRC-32), else None."""
    if deflated is None or not array.flags.c_contiguous:
        return None
    header = _npy_header(array)
    if len(header) + array.nbytes != deflated.size:
        return None
    crc = zlib.crc32(array.data.cast("B"), zlib.crc32(header))
    return deflated if crc == deflated.crc else None


def _save_npz(
    path: Path, arrays: dict[str, Any], deflated: dict[str, Deflated] | None = None
) -> None:
    """`numpy.savez_compressed` at zlib level `NPZ_COMPRESSLEVEL` for the members worth
    deflating (`NPZ_DEFLATE_BELOW`), the others stored: the same .npz format (`numpy.load`
    reads it), one NAME.npy member per array. A member in `deflated` (`LogDeflater`) that
    still holds the array is written from its stream (zipfile computes its CRC and sizes
    from the data written, as for any member)."""
    deflated = deflated or {}
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED, compresslevel=NPZ_COMPRESSLEVEL) as z:
        for name, value in arrays.items():
            array = np.asanyarray(value)
            member_name: str | zipfile.ZipInfo = f"{name}.npy"
            ahead = None
            if not _worth_deflating(array):
                member_name = zipfile.ZipInfo(f"{name}.npy", time.localtime(time.time())[:6])
                member_name.compress_type = zipfile.ZIP_STORED
            else:
                ahead = _deflated_ahead(array, deflated.get(name))
            with z.open(member_name, "w", force_zip64=True) as member:
                if ahead is not None and hasattr(member, "_compressor"):
                    member._compressor = _Deflated(ahead.stream)
                np.lib.format.write_array(member, array, allow_pickle=True)


def _worth_deflating(array: NDArray[Any]) -> bool:
    """`NPZ_SAMPLE` bytes of the array's data, in four runs spread over it (a log often
    starts at rest), deflate (level `NPZ_COMPRESSLEVEL`) to at most `NPZ_DEFLATE_BELOW` of
    their size (object arrays and empty ones: True)."""
    if array.dtype.hasobject or array.size == 0:
        return True
    flat = np.ravel(array)
    run = max(1, NPZ_SAMPLE // (4 * max(1, array.itemsize)))
    if flat.size <= 4 * run:
        sample = flat.tobytes()
    else:
        starts = np.linspace(0, flat.size - run, 4).astype(int)
        sample = b"".join(flat[i : i + run].tobytes() for i in starts)
    return len(zlib.compress(sample, NPZ_COMPRESSLEVEL)) <= NPZ_DEFLATE_BELOW * len(sample)
