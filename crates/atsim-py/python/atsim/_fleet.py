"""The fleet: every car of an EPA Test Car List against EPA's figures, on threads, Dask or Ray."""

from __future__ import annotations

import math
import os
import stat
import time
import warnings
from typing import Any, Dict, List, NamedTuple, Optional, Tuple

from . import _distributed, _native
from ._native import ParameterError

#: Largest Test Car List read, bytes (the CLI's limit).
_MAX_FILE_BYTES = 256 << 20

#: The ``fleet.csv`` columns, in file order.
FLEET_COLUMNS: Tuple[str, ...] = (
    "test_vehicle_id", "configuration", "make", "model", "family", "vehicle_type",
    "displacement_l", "rated_hp", "gears", "etw_lb", "city_mpg", "highway_mpg",
    "city_mpg_measured", "highway_mpg_measured", "city_error_pct", "highway_error_pct",
    "bag1_mpg", "bag2_mpg", "bag3_mpg", "bag1_mpg_measured", "bag2_mpg_measured",
    "bag3_mpg_measured", "time_outside_band_s", "time_outside_band_full_throttle_s",
    "measured_note",
)
#: The ``skipped.csv`` columns.
SKIPPED_COLUMNS: Tuple[str, ...] = ("test_vehicle_id", "configuration", "make", "model", "reason")


class Fleet(NamedTuple):
    """What :func:`fleet` returns: ``cars, skipped, summary = atsim.fleet(...)``."""

    #: One row per modelled car, the ``fleet.csv`` columns (missing measurements are NaN).
    cars: Any
    #: One row per car not modelled, the ``skipped.csv`` columns (``reason`` names the field).
    skipped: Any
    #: The ``summary.json`` content (without ``outputs``: nothing is written).
    summary: Dict[str, Any]


def _run_chunk(text: str, indices: List[int], model: str, threads: Optional[int]) -> List[Any]:
    """Runs on a worker: the cars ``indices`` of the file, in Rust."""
    return _native.fleet_chunk(text, indices, model, threads)


def fleet(
    csv_path: "os.PathLike[str] | str",
    *,
    model: str = "dynamic",
    backend: str = "threads",
    client: Any = None,
    threads: Optional[int] = None,
    chunk_size: Optional[int] = None,
    progress: bool = True,
) -> Fleet:
    """Build every car of an EPA Test Car List from its specs and drive it through FTP-75 and
    HWFET, against EPA's measurements: ``atsim fleet FILE.csv --model MODEL`` from Python.

    - ``csv_path``: the Test Car List CSV as EPA publishes it (see the README's "Fleet").
    - ``model``: ``"dynamic"`` or ``"quasi-static"`` (the CLI's ``--model``).
    - ``backend``: ``"threads"`` (Rust threads here, ``threads`` of them, default one per core),
      ``"dask"`` or ``"ray"`` (``client`` as for :func:`sweep`: a ``distributed.Client``, a
      scheduler or Ray address, or by default a local cluster).
    - ``chunk_size``: cars per shipped chunk (default: about 20 chunks on threads, four per
      worker on a cluster); ``progress``: a tqdm bar over the chunks when installed.

    Each chunk runs in Rust on a worker with the GIL released; the file's text goes to each
    worker once. Returns a :class:`Fleet` ``(cars, skipped, summary)``: ``cars`` a pandas
    DataFrame with the columns of ``fleet.csv`` (full precision; the CLI rounds to 3 decimals),
    ``skipped`` a DataFrame with those of ``skipped.csv`` (the cars skipped reading the file, then
    any whose simulation failed, ``reason`` ``"simulation failed: ..."``: a failed car is a row
    there, never a lost fleet), ``summary`` the ``summary.json`` keys (``file``, ``cars_in_file``,
    ``cars_modelled``, ``cars_skipped``, ``cars_without_reference``, ``jobs`` (threads or cluster
    workers), ``model``,
    ``wall_s``, ``city``, ``highway``, ``bag1_over_bag3``, ``bag2_over_bag3``, ``worst``,
    ``by_gears``, ``by_vehicle_type``) except ``outputs``. Cars that left EPA's speed band (their
    figures not comparable with EPA's) are listed in ``summary["cars_outside_band"]`` and named
    in a ``UserWarning``, the warning ``atsim fleet`` prints.

    Raises :class:`ParameterError` for an unreadable file, a file without a required column,
    a bad ``model``, ``threads`` or ``chunk_size``; :class:`SweepError` for a bad backend or an
    unreachable cluster.
    """
    import pandas as pd

    name = os.fspath(csv_path)
    if model not in ("dynamic", "quasi-static"):
        raise ParameterError(f"model = '{model}': must be dynamic or quasi-static")
    threads = _distributed.check_threads(threads)
    if chunk_size is not None and chunk_size < 1:
        raise ParameterError(f"chunk_size = {chunk_size}: must be at least 1")
    try:
        if not stat.S_ISREG(os.stat(name).st_mode):
            # Refused before it is opened: opening a FIFO with no writer blocks for ever.
            raise ValueError("not a regular file (a folder, FIFO or device)")
        with open(name, "rb") as f:
            raw = f.read(_MAX_FILE_BYTES + 1)
        if len(raw) > _MAX_FILE_BYTES:
            raise ValueError(f"larger than {_MAX_FILE_BYTES} bytes")
        text = raw.decode("utf-8")
    except (OSError, ValueError) as e:
        reason = e.strerror if isinstance(e, OSError) and e.strerror else str(e)
        raise ParameterError(f"cannot read Test Car List '{name}': {reason}") from None
    n = _native.fleet_count(text, name)

    start = time.perf_counter()
    with _distributed.Session(backend, client) as session:
        if backend == "threads":
            jobs = threads or os.cpu_count() or 1
            size = chunk_size or max(4 * jobs, math.ceil(n / 20))
            worker_threads = threads
        else:
            jobs = session.workers()
            size = chunk_size or max(1, math.ceil(n / (4 * jobs)))
            worker_threads = 1
        chunks = [
            (list(range(i, min(i + size, n))), model, worker_threads) for i in range(0, n, size)
        ]
        results = _distributed.map_calls(
            _run_chunk, chunks, session, "fleet", progress, shared=(0, text)
        )
    wall = time.perf_counter() - start

    cells: List[Any] = []
    for (indices, _, _), res in zip(chunks, results):
        if isinstance(res, BaseException):
            cells.extend((None, f"{type(res).__name__}: {res}") for _ in indices)
        else:
            cells.extend(res)
    rows, skipped, figures, band = _native.fleet_report(text, name, cells, model)
    if band is not None:
        # What the CLI prints on stderr; the columns alone go unnoticed in a notebook.
        warnings.warn(band, UserWarning, stacklevel=2)
    cars = pd.DataFrame(rows, columns=list(FLEET_COLUMNS))
    sk = pd.DataFrame(skipped, columns=list(SKIPPED_COLUMNS))
    read_skipped = len(skipped) - (n - len(rows))
    summary: Dict[str, Any] = {
        "file": name,
        "cars_in_file": n + read_skipped,
        "cars_modelled": len(rows),
        "cars_skipped": len(skipped),
        "cars_without_reference": int((cars["measured_note"].fillna("") != "").sum()),
        "jobs": jobs,
        "model": model,
        "wall_s": wall,
        **figures,
    }
    return Fleet(cars, sk, summary)
