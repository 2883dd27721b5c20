"""atsim: automatic-transmission car powertrain simulator (Rust core).

A thin Python layer over the Rust library: every rule, number and error message is the
library's (the same as the ``atsim`` command line's).

>>> import atsim
>>> car = atsim.Vehicle.preset("compact").with_params({"vehicle.mass_kg": 1450})
>>> run = atsim.simulate(car, cycle="udds")
>>> run.summary["fuel"]["l_per_100km"]  # doctest: +SKIP
>>> run.signals["vehicle_speed_kmh"]    # numpy arrays, the signals.csv columns
... # doctest: +SKIP

Main entry points: :class:`Vehicle`, :func:`simulate`, :func:`simulate_many`, :func:`check`,
:func:`falsify`, :func:`benchmark_model`, :func:`sweep`, :func:`fleet`. Errors are :class:`AtsimError` and its
subclasses :class:`ParameterError`, :class:`ScenarioError`, :class:`SimulationError`,
:class:`RequirementError` and :class:`SweepError`.
"""

from __future__ import annotations

import numbers
import operator
import time as _time
from typing import Any, Dict, Iterable, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np

from . import _native
from ._native import (
    AtsimError,
    ParameterError,
    RequirementError,
    ScenarioError,
    SimulationError,
    Vehicle,
)

__all__ = [
    "AtsimError",
    "ParameterError",
    "ScenarioError",
    "SimulationError",
    "RequirementError",
    "SweepError",
    "Vehicle",
    "Run",
    "simulate",
    "simulate_many",
    "check",
    "falsify",
    "benchmark_model",
    "sweep",
    "fleet",
    "Fleet",
    "presets",
    "maneuvers",
    "cycles",
    "signals",
    "REQUIREMENTS",
]

#: The built-in requirement names (ARCH-COMP AT1, AT2, AT51..AT54, AT6a, AT6b, AT6c, AT6abc).
REQUIREMENTS: Tuple[str, ...] = tuple(_native.requirement_names())


class SweepError(AtsimError):
    """A sweep could not run as a whole (no variants, no cases, an unreachable cluster)."""


def signals() -> Dict[str, Dict[str, Any]]:
    """The signals of a run, from the library's one table: ``{name: {"unit", "description",
    "column"}}``, the ``signals.csv`` / :attr:`Run.signals` columns in file order (``column``
    true), then the names derived from them that requirements may use (``speed_mph``, ``rpm``).
    """
    return {
        n: {"unit": u, "description": d, "column": c} for n, u, d, c in _native.signal_table()
    }


def presets() -> Dict[str, str]:
    """The built-in cars: ``{name: description}``."""
    return dict(_native.catalogue()[0])


def maneuvers() -> Dict[str, str]:
    """The built-in manoeuvres: ``{name: description}``."""
    return dict(_native.catalogue()[1])


def cycles() -> Dict[str, str]:
    """The built-in drive cycles: ``{name: description}``."""
    return dict(_native.catalogue()[2])


class Run:
    """A finished run.

    Attributes are computed on first use and kept:

    - ``signals``: the ``signals.csv`` columns, ``{name: numpy array}`` (``gear``,
      ``lockup_locked`` and ``shift_phase`` as integers);
    - ``shifts``: the ``shifts.csv`` columns;
    - ``summary``: the ``summary.json`` content as a dict (without ``outputs``).

    :meth:`figures` gives the summary's numbers flat. A run pickles (as its arrays, summary and
    figures).
    """

    __slots__ = ("_data", "_signals", "_shifts", "_summary", "_figures")

    def __init__(self, data: Any) -> None:
        self._data = data
        self._signals: Optional[Dict[str, np.ndarray]] = None
        self._shifts: Optional[Dict[str, np.ndarray]] = None
        self._summary: Optional[Dict[str, Any]] = None
        self._figures: Optional[Dict[str, Union[int, float]]] = None

    @property
    def signals(self) -> Dict[str, np.ndarray]:
        """The sampled signals, ``signals.csv``'s columns as numpy arrays."""
        if self._signals is None:
            self._signals = self._data.signals()
        return self._signals

    @property
    def shifts(self) -> Dict[str, np.ndarray]:
        """The gear changes, ``shifts.csv``'s columns as numpy arrays."""
        if self._shifts is None:
            self._shifts = self._data.shifts()
        return self._shifts

    @property
    def summary(self) -> Dict[str, Any]:
        """The run's ``summary.json`` content."""
        if self._summary is None:
            self._summary = self._data.summary()
        return self._summary

    def figures(self) -> Dict[str, Union[int, float]]:
        """The summary's numbers flat, as :func:`sweep`'s columns name them: ``seed`` through
        ``passing`` gives ``{"shift_count": 5, "distance_m": 841.73..., "energy.residual_rel":
        ..., ...}`` (``fuel.*`` too for a car with a fuel model). The counts (``shift_count``,
        ``final_gear``, ``integrator_steps``, ``rejected_steps``, ``rhs_evaluations``) are ints,
        every other figure a float."""
        if self._figures is None:
            self._figures = self._data.figures()
        return dict(self._figures)

    def to_pandas(self, table: str = "signals") -> Any:
        """``signals`` (default) or ``shifts`` as a pandas DataFrame (needs pandas)."""
        import pandas as pd

        return pd.DataFrame(self._table(table))

    def to_polars(self, table: str = "signals") -> Any:
        """``signals`` (default) or ``shifts`` as a polars DataFrame (needs polars)."""
        import polars as pl

        return pl.DataFrame(self._table(table))

    def _table(self, table: str) -> Dict[str, np.ndarray]:
        if table == "signals":
            return self.signals
        if table == "shifts":
            return self.shifts
        raise ParameterError(f"table = '{table}': must be 'signals' or 'shifts'")

    def __getstate__(self) -> Dict[str, Any]:
        return {"signals": self.signals, "shifts": self.shifts, "summary": self.summary,
                "figures": self.figures()}

    def __setstate__(self, state: Dict[str, Any]) -> None:
        self._data = None
        self._signals = state["signals"]
        self._shifts = state["shifts"]
        self._summary = state["summary"]
        self._figures = state["figures"]

    def __repr__(self) -> str:
        s = self.summary
        return (
            f"Run({s['preset']!r} / {s['maneuver']!r}: {s['duration_s']} s, "
            f"{s['shift_count']} shifts, final speed {s['final_speed_kmh']:.1f} km/h)"
        )


VehicleLike = Union[Vehicle, str]
CycleLike = Union[str, Tuple[Sequence[float], Sequence[float]]]


def _prepare(
    vehicle: VehicleLike,
    maneuver: Optional[str] = None,
    scenario: Any = None,
    cycle: Optional[CycleLike] = None,
    duration: Optional[float] = None,
    sample_period: float = 0.01,
) -> Any:
    for name, v in (("duration", duration), ("sample_period", sample_period)):
        if isinstance(v, bool):
            # A bool is an int to Python: True would run for 1 s.
            raise TypeError(f"{name} = {v}: must be a number, not a bool")
        if v is not None and not isinstance(v, numbers.Real):
            # Named here: the native conversion's message ("must be real number, not str")
            # named no argument.
            raise TypeError(f"{name} = {v!r}: must be a number (got {type(v).__name__})")
    if maneuver is not None and not isinstance(maneuver, str):
        raise TypeError(
            f"maneuver = {maneuver!r}: must be a manoeuvre name, a str (got {type(maneuver).__name__})"
        )
    return _native.prepare(vehicle, maneuver, scenario, cycle, duration, sample_period)


def simulate(
    vehicle: VehicleLike,
    *,
    maneuver: Optional[str] = None,
    scenario: Any = None,
    cycle: Optional[CycleLike] = None,
    duration: Optional[float] = None,
    sample_period: float = 0.01,
) -> Run:
    """Simulate ``vehicle`` (a :class:`Vehicle` or a preset name) as ``atsim run`` does.

    Give at most one input (default: the manoeuvre ``passing``):

    - ``maneuver``: a built-in manoeuvre name (see :func:`maneuvers`);
    - ``scenario``: a scenario file's path, its TOML text, or a dict of the same tables
      (``{"duration_s": 10, "throttle_pct": {"interpolation": "linear", "points": [[0, 0],
      [5, 100]]}}``), validated as a file is;
    - ``cycle``: a built-in cycle name (see :func:`cycles`), a CSV path
      (``time_s,speed_mps[,grade_pct]``) or a ``(time_s, speed_mps)`` pair of arrays, followed
      by the car's closed-loop driver.

    ``duration`` (s) shortens or lengthens the run; ``sample_period`` (s) is the output grid.
    The simulation runs in Rust with the GIL released.

    Raises :class:`ParameterError`, :class:`ScenarioError` or :class:`SimulationError` with the
    CLI's one-line message.
    """
    job = _prepare(vehicle, maneuver, scenario, cycle, duration, sample_period)
    return Run(_native.run_job(job))


#: The arguments of a :func:`simulate_many` job besides ``vehicle``.
_JOB_KEYS = ("maneuver", "scenario", "cycle", "duration", "sample_period")


def simulate_many(jobs: Iterable[Mapping[str, Any]], threads: Optional[int] = None) -> List[Run]:
    """Run many simulations in parallel in Rust (GIL released), one per job.

    Each job is a dict of :func:`simulate`'s arguments, ``vehicle`` included:
    ``{"vehicle": car, "cycle": "udds"}``. ``threads`` defaults to one per core. Every job is
    checked before any runs; the first failed run raises its error (the message names the job
    index).
    """
    prepared = []
    for i, j in enumerate(jobs):
        j = dict(j)
        try:
            vehicle = j.pop("vehicle")
        except KeyError:
            raise ParameterError(f"jobs[{i}]: missing 'vehicle'") from None
        bad = [k for k in j if k not in _JOB_KEYS]
        if bad:
            raise ParameterError(
                f"jobs[{i}]: unknown argument '{bad[0]}'; expected one of vehicle, "
                + ", ".join(_JOB_KEYS)
            )
        try:
            prepared.append(_prepare(vehicle, **j))
        except TypeError as e:
            raise ParameterError(f"jobs[{i}]: {e}") from None
        except AtsimError as e:
            raise type(e)(f"jobs[{i}]: {e}") from None
    out = []
    for i, r in enumerate(_native.run_jobs(prepared, threads)):
        if isinstance(r, BaseException):
            raise type(r)(f"jobs[{i}]: {r}")
        out.append(Run(r))
    return out


TraceLike = Union[Run, Mapping[str, Any]]


def check(
    run_or_trace: TraceLike,
    requirements: Optional[Sequence[str]] = None,
    spec: Union[str, Sequence[str], None] = None,
) -> List[Dict[str, Any]]:
    """Evaluate STL requirements on a run or on any trace, as ``atsim check`` does.

    ``run_or_trace`` is a :class:`Run` or a dict of equally long arrays with a ``time_s`` key
    (seconds, strictly increasing) and any named signals (a measurement, another tool's output,
    a ``signals.csv`` read with pandas). ``speed_mph`` and ``rpm`` are derived from
    ``vehicle_speed_mps`` and ``engine_speed_rpm`` when absent.

    ``requirements``: built-in names (``"AT1"``, ... or ``"all"``, see :data:`REQUIREMENTS`);
    ``spec``: one formula or a list of formulas over the trace's signal names.

    Returns one dict per requirement: ``name``, ``formula`` (canonical), ``robustness``
    (float), ``holds`` (robustness > 0) and ``decisive_time_s``. A formula whose verdict rests
    on an empty window (it looks past the end of the trace, ``eventually[40,50] ...`` on a 30 s
    run: robustness infinite) raises :class:`RequirementError`, as ``atsim check`` refuses it.
    """
    trace = run_or_trace.signals if isinstance(run_or_trace, Run) else run_or_trace
    if not isinstance(trace, Mapping):
        raise RequirementError("trace: expected an atsim.Run or a dict of arrays with 'time_s'")
    if "time_s" not in trace:
        raise RequirementError(
            f"trace: needs a 'time_s' array (has {', '.join(map(str, trace)) or 'nothing'})"
        )
    time = _floats(trace["time_s"], "time_s")
    signals = [(str(k), _floats(v, str(k))) for k, v in trace.items() if k != "time_s"]
    reqs = [requirements] if isinstance(requirements, str) else list(requirements or [])
    specs = [spec] if isinstance(spec, str) else list(spec or [])
    what = "the run" if isinstance(run_or_trace, Run) else "the trace"
    return _native.check_trace(time, signals, reqs, specs, what)


def _floats(v: Any, name: str) -> List[float]:
    try:
        a = np.asarray(v, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise RequirementError(f"trace: {name}: not an array of numbers ({e})") from None
    if a.ndim != 1:
        raise RequirementError(f"trace: {name}: must be one-dimensional, has shape {a.shape}")
    return a.tolist()


def benchmark_model(
    times: Any, throttle: Any, brake: Any, interpolation: str = "previous"
) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The ARCH-COMP automatic-transmission benchmark (preset ``sldemo``) as a function.

    ``times`` (s, strictly increasing), ``throttle`` (%, 0..100) and ``brake`` (lbf ft, >= 0,
    the benchmark's unit) are the sampled inputs; each value is held until the next sample
    (``interpolation="previous"``) or joined linearly (``"linear"``). Returns numpy arrays
    ``(t, speed_mph, rpm, gear)`` on the benchmark's 0.01 s grid over
    ``times[0]..times[-1]`` (the run starts at 0 s; before ``times[0]`` the first values hold):
    the shape psy-taliro's blackbox and rtamt's monitors take.
    """
    # float64 arrays are read in place, anything else through numpy.asarray (in Rust).
    return _native.benchmark_model(times, throttle, brake, interpolation)


def falsify(
    vehicle: VehicleLike = "sldemo",
    *,
    requirement: Optional[str] = None,
    spec: Optional[str] = None,
    instance: int = 2,
    budget: int = 300,
    seed: int = 1,
    trials: Optional[int] = None,
    jobs: Optional[int] = None,
    initial_samples: Optional[int] = None,
    sigma0: Optional[float] = None,
    population: Optional[int] = None,
    bound_margin: Optional[float] = None,
    corners: bool = True,
    all_points: bool = False,
    backend: str = "threads",
    client: Any = None,
) -> Dict[str, Any]:
    """Search the benchmark's throttle and brake inputs for a violation, as ``atsim falsify``.

    The options are the CLI's: ``requirement`` (a built-in name) or ``spec`` (a formula),
    ``instance`` (1: piecewise-linear, 2: piecewise-constant), ``budget`` (simulations per
    search), ``seed``, ``trials`` (a campaign of that many searches, trial ``i`` with seed
    ``seed + i``), ``jobs`` (threads), ``initial_samples``, ``sigma0``, ``population``,
    ``bound_margin``, ``corners`` (``False`` is ``--no-corners``) and ``all_points``
    (``--all-points``).

    One search returns the ``falsification.json`` content (``falsified``, ``robustness``,
    ``simulations``, ``best_point``, ``input``, ...); a campaign returns the ``campaign.json``
    content. With ``backend="dask"`` or ``"ray"`` (and ``client`` as for :func:`sweep`) the
    trials of a campaign are spread over the cluster's workers; the statistics are the same.
    """
    counts = (("instance", instance), ("budget", budget), ("seed", seed), ("trials", trials),
              ("initial_samples", initial_samples), ("population", population))
    for name, n in counts:
        # Checked here: a negative int would reach Rust's unsigned arguments as an OverflowError.
        if n is not None and not _is_count(n):
            raise ParameterError(f"{name} = {n!r}: must be a whole number >= 0")
    car = Vehicle.preset(vehicle) if isinstance(vehicle, str) else vehicle
    opts = (initial_samples, sigma0, population, bound_margin, corners, all_points)
    if backend == "threads" or trials is None:
        if backend not in ("threads", "dask", "ray"):
            raise ParameterError(f"backend = '{backend}': must be threads, dask or ray")
        return _native.falsify_local(
            car, requirement, spec, instance, budget, seed, trials, jobs, *opts
        )
    from . import _distributed

    if trials < 1:
        raise ParameterError(f"trials = {trials}: must be at least 1")
    # Refuse bad options before anything is shipped.
    _native.falsify_local(car, requirement, spec, instance, 1, seed, None, 1, *opts)
    start = _time.perf_counter()
    args = [(requirement, spec, instance, budget, seed, i, *opts) for i in range(trials)]
    with _distributed.Session(backend, client) as session:
        results = _distributed.map_calls(
            _falsify_trial, args, session, "falsify", shared=(0, car)
        )
    per_trial = []
    for i, r in enumerate(results):
        if isinstance(r, BaseException):
            raise AtsimError(f"trial {i}: {r}")
        per_trial.append(r)
    c = _native.campaign_from_trials(per_trial, _time.perf_counter() - start)
    c["requirement"] = requirement if requirement is not None else "spec"
    c["instance"] = instance
    return c


def _is_count(n: Any) -> bool:
    """``n`` is a whole number >= 0 (a Python or numpy integer, not a bool)."""
    if isinstance(n, bool):
        return False
    try:
        return operator.index(n) >= 0
    except TypeError:
        return False


def _falsify_trial(*args: Any) -> Dict[str, Any]:
    return _native.falsify_trial(*args)


from ._fleet import Fleet, fleet  # noqa: E402
from ._sweep import sweep  # noqa: E402
