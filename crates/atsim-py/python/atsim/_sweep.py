"""Parameter sweeps: design variants x cases, on threads, Dask or Ray."""

from __future__ import annotations

import math
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple, Union

from . import _distributed, _native
from ._native import ParameterError, Vehicle

_CASE_KEYS = ("maneuver", "scenario", "cycle", "duration", "sample_period", "name")


def _case(c: Any, i: int, maneuvers: Mapping[str, str], cycles: Mapping[str, str]) -> Dict[str, Any]:
    if isinstance(c, str):
        if c in maneuvers:
            return {"maneuver": c, "name": c}
        if c in cycles:
            return {"cycle": c, "name": c}
        raise _distributed.sweep_error(
            f"cases[{i}] = '{c}': not a manoeuvre ({', '.join(maneuvers)}) "
            f"or a cycle ({', '.join(cycles)}); give a dict for files or scenarios"
        )
    if isinstance(c, Mapping):
        bad = [k for k in c if k not in _CASE_KEYS]
        if bad:
            raise _distributed.sweep_error(
                f"cases[{i}]: unknown key '{bad[0]}'; expected one of {', '.join(_CASE_KEYS)}"
            )
        d = dict(c)
        if "name" not in d:
            for k in ("maneuver", "cycle"):
                if isinstance(d.get(k), str):
                    d["name"] = d[k]
                    break
            else:
                if isinstance(d.get("scenario"), str) and "\n" not in d["scenario"]:
                    d["name"] = d["scenario"]
                else:
                    d["name"] = f"case{i}"
        return d
    raise _distributed.sweep_error(
        f"cases[{i}] = {c!r}: expected a manoeuvre or cycle name, or a dict of simulate()'s "
        "arguments (maneuver, scenario, cycle, duration, sample_period, name)"
    )


def _variants(variants: Any) -> List[Dict[str, Any]]:
    try:
        import pandas as pd

        if isinstance(variants, pd.DataFrame):
            variants = variants.to_dict("records")
    except ImportError:
        pass
    if isinstance(variants, Mapping):
        raise _distributed.sweep_error(
            "variants: expected a list of override dicts or a DataFrame, not one dict "
            "(wrap it in a list)"
        )
    out = []
    for i, v in enumerate(variants):
        if not isinstance(v, Mapping):
            raise _distributed.sweep_error(
                f"variants[{i}] = {v!r}: expected a dict of key paths to values"
            )
        out.append({str(k): v[k] for k in v})
    if not out:
        raise _distributed.sweep_error(
            "variants: empty; give at least one override dict ([{}] runs the base car)"
        )
    return out


# Figures that are counts (ints from Rust): their columns are int64, or pandas' nullable Int64
# when a failed run's row has none (pandas would make them floats).
_COUNT_COLUMNS = tuple(_native.COUNT_FIGURES)


def _run_chunk(base: Vehicle, pairs: List[Tuple[Dict[str, Any], int]], cases: List[Dict[str, Any]],
               threads: Optional[int]) -> List[Tuple[Optional[Dict[str, Union[int, float]]], Optional[str]]]:
    """Runs on a worker: one chunk of (overrides, case index) pairs, in Rust."""
    return _native.sweep_chunk(base, pairs, cases, threads)


def sweep(
    base: Union[Vehicle, str],
    variants: Any,
    cases: Union[str, Mapping[str, Any], Sequence[Any]],
    backend: str = "threads",
    client: Any = None,
    *,
    chunk_size: Optional[int] = None,
    threads: Optional[int] = None,
    progress: bool = True,
) -> Any:
    """Run every variant of ``base`` through every case; one DataFrame row per (variant, case).

    - ``base``: a :class:`Vehicle` or a preset name.
    - ``variants``: a list of override dicts (``{"vehicle.mass_kg": 1450, ...}``, the vehicle
      file's key paths as in :meth:`Vehicle.with_params`; ``{}`` is the base car) or a pandas
      DataFrame whose columns are key paths.
    - ``cases``: manoeuvre or cycle names, or dicts of :func:`simulate`'s arguments
      (``{"cycle": "udds"}``, ``{"scenario": {...}, "name": "hill"}``); an optional ``name``
      labels the row (a case given by name is named after its manoeuvre or cycle; no two cases
      may share a name).
    - ``backend``: ``"threads"`` (Rust threads here; ``threads`` of them, default one per core),
      ``"dask"`` (a ``distributed.Client`` in ``client``, a scheduler address, or by default a
      new ``LocalCluster`` of one single-threaded worker process per core) or ``"ray"``
      (``ray.init()`` locally, or ``client`` as a Ray address).

    The work is shipped in chunks of ``chunk_size`` runs (default: about four chunks per worker
    thread), each run in Rust on a worker; cars and results pickle. Columns: ``variant`` (index),
    the override key paths, ``case``, the summary figures (``duration_s``, ``final_speed_kmh``,
    ``distance_m``, ``shift_count``, ``energy.residual_rel``, ``fuel.fuel_g``,
    ``fuel.l_per_100km``, ``trace.speed_rmse_kmh``, ...: those of
    ``atsim::summary::RunSummary::figures``; the counts ``shift_count``, ``final_gear``,
    ``integrator_steps``, ``rejected_steps`` and ``rhs_evaluations`` are int64, pandas' nullable
    Int64 when a row failed) and ``error`` (``None``, or the message of a failed run: a failed
    case is a row, never a lost sweep).
    """
    import pandas as pd

    car = Vehicle.preset(base) if isinstance(base, str) else base
    if not isinstance(car, Vehicle):
        raise ParameterError(f"base = {base!r}: expected an atsim.Vehicle or a preset name")
    vs = _variants(variants)
    if isinstance(cases, (str, Mapping)):
        cases = [cases]
    maneuvers, cycles = dict(_native.catalogue()[1]), dict(_native.catalogue()[2])
    cs = [_case(c, i, maneuvers, cycles) for i, c in enumerate(cases)]
    if not cs:
        raise _distributed.sweep_error("cases: empty; give at least one manoeuvre, cycle or scenario")
    # A row is known by (variant, case): two cases of one name would be told apart by nothing.
    first: Dict[str, int] = {}
    for i, c in enumerate(cs):
        j = first.setdefault(str(c["name"]), i)
        if j != i:
            raise _distributed.sweep_error(
                f"cases[{i}]: name '{c['name']}' is also cases[{j}]'s; the rows are told apart "
                "by the case's name: give each case its own \"name\""
            )
    native_cases = [{k: v for k, v in c.items() if k != "name"} for c in cs]
    pairs = [(v, ci) for v in vs for ci in range(len(cs))]
    keys = [(vi, ci) for vi in range(len(vs)) for ci in range(len(cs))]

    if chunk_size is not None and (
        isinstance(chunk_size, bool) or not isinstance(chunk_size, int) or chunk_size < 1
    ):
        raise ParameterError(f"chunk_size = {chunk_size!r}: must be a whole number at least 1")
    threads = _distributed.check_threads(threads)
    with _distributed.Session(backend, client) as session:
        if chunk_size is None:
            w = threads if backend == "threads" and threads else session.workers()
            if backend == "threads":
                # Each chunk runs on all the threads: about 20 chunks (a progress bar), each
                # big enough to keep every thread busy.
                chunk_size = max(4 * w, math.ceil(len(pairs) / 20))
            else:
                chunk_size = max(1, math.ceil(len(pairs) / (4 * w)))
        worker_threads = threads if backend == "threads" else 1
        chunks = [
            (pairs[i : i + chunk_size], native_cases, worker_threads)
            for i in range(0, len(pairs), chunk_size)
        ]
        results = _distributed.map_calls(
            _run_chunk, chunks, session, "sweep", progress, shared=(0, car)
        )

    rows: List[Dict[str, Any]] = []
    override_cols: Dict[str, None] = {}
    figure_cols: Dict[str, None] = {}
    for v in vs:
        override_cols.update(dict.fromkeys(v))
    k = 0
    for (chunk_pairs, _, _), res in zip(chunks, results):
        for j in range(len(chunk_pairs)):
            vi, ci = keys[k]
            k += 1
            row: Dict[str, Any] = {"variant": vi, **vs[vi], "case": cs[ci]["name"]}
            if isinstance(res, BaseException):
                row["error"] = f"{type(res).__name__}: {res}"
            else:
                figs, err = res[j]
                if figs is not None:
                    figure_cols.update(dict.fromkeys(figs))
                    row.update(figs)
                row["error"] = err
            rows.append(row)
    columns = ["variant", *override_cols, "case", *figure_cols, "error"]
    df = pd.DataFrame(rows, columns=columns)
    for col in _COUNT_COLUMNS:
        if col in figure_cols:
            df[col] = df[col].astype("int64" if df[col].notna().all() else "Int64")
    return df
