"""Type stubs of the compiled module ``atsim._native`` (use it through ``atsim``)."""

from os import PathLike
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

class AtsimError(ValueError):
    """Base class of every atsim error (a ValueError); the message is the CLI's one-line error."""

class ParameterError(AtsimError):
    """A vehicle parameter, override, preset name or option broke a rule."""

class ScenarioError(AtsimError):
    """A manoeuvre, scenario, cycle or input signal broke a rule."""

class SimulationError(AtsimError):
    """A run failed (the integrator could not continue)."""

class RequirementError(AtsimError):
    """An STL requirement could not be parsed or evaluated on the trace."""

class Vehicle:
    """A car: a validated vehicle configuration (immutable; pickles as its TOML)."""

    @staticmethod
    def preset(name: str) -> Vehicle:
        """The built-in car ``name`` (``seed``, ``sldemo``, ``compact``)."""
    @staticmethod
    def from_toml(path_or_text: Union[str, PathLike[str]]) -> Vehicle:
        """A vehicle file (TOML, as ``atsim preset show`` prints): a path or the text itself,
        read as ``atsim run --vehicle`` reads it (``base = ...`` extends a preset or a file)."""
    def to_toml(self) -> str:
        """The car as a vehicle file; it reads back bit for bit."""
    def with_params(self, params: Mapping[str, Any]) -> Vehicle:
        """A copy with parameters replaced by key path (``{"vehicle.mass_kg": 1450}``),
        validated exactly as a vehicle file is."""
    @property
    def name(self) -> str:
        """The car's name."""
    def to_dict(self) -> Dict[str, Any]:
        """Every parameter as nested dicts (the vehicle file's tables)."""
    def __eq__(self, other: object) -> bool: ...

COUNT_FIGURES: List[str]
"""The figures that are counts (ints in ``RunData.figures``)."""

class Job:
    """One prepared run (car, inputs, options)."""

class RunData:
    """The raw result of one run (wrapped by ``atsim.Run``)."""

    def signals(self) -> Dict[str, np.ndarray]: ...
    def shifts(self) -> Dict[str, np.ndarray]: ...
    def summary(self) -> Dict[str, Any]: ...
    def figures(self) -> Dict[str, Union[int, float]]: ...

def prepare(
    vehicle: Union[Vehicle, str],
    maneuver: Optional[str] = None,
    scenario: Any = None,
    cycle: Any = None,
    duration: Optional[float] = None,
    sample_period: float = 0.01,
) -> Job:
    """Prepares one run as ``atsim run`` selects it."""

def run_job(job: Job) -> RunData:
    """Runs one job (GIL released)."""

def run_jobs(jobs: Sequence[Job], threads: Optional[int] = None) -> List[Union[RunData, AtsimError]]:
    """Runs jobs in parallel in Rust (GIL released); a failed job's entry is its exception."""

def sweep_chunk(
    base: Vehicle,
    pairs: Sequence[Tuple[Mapping[str, Any], int]],
    cases: Sequence[Mapping[str, Any]],
    threads: Optional[int] = None,
) -> List[Tuple[Optional[Dict[str, Union[int, float]]], Optional[str]]]:
    """One chunk of a sweep: ``(figures, error)`` per (overrides, case index) pair."""

def fleet_count(text: str, name: str) -> int:
    """The number of cars of an EPA Test Car List that are modelled (``name`` labels the error
    of a file without a required column)."""

def fleet_chunk(
    text: str,
    indices: Sequence[int],
    model: str,
    threads: Optional[int] = None,
) -> List[Tuple[Optional[Tuple[float, float, float, float, float, float, float]], Optional[str]]]:
    """One chunk of a fleet: ``((city, highway, bag1, bag2, bag3) mpg + (time outside EPA's
    speed band, of it at full throttle) s, error)`` per car index (of the modelled cars),
    predicted in Rust with the GIL released."""

def fleet_report(
    text: str,
    name: str,
    results: Sequence[Tuple[Optional[Tuple[float, float, float, float, float, float, float]], Optional[str]]],
    model: str,
) -> Tuple[List[Dict[str, Any]], List[Dict[str, Any]], Dict[str, Any], Optional[str]]:
    """The ``fleet.csv`` rows, the ``skipped.csv`` rows, the figures of ``summary.json`` from
    the predictions of every modelled car, and the warning ``atsim fleet`` prints when cars left
    EPA's speed band (else None)."""

def check_trace(
    time: Sequence[float],
    signals: Sequence[Tuple[str, Sequence[float]]],
    requirements: Sequence[str],
    specs: Sequence[str],
    what: str = "the trace",
) -> List[Dict[str, Any]]:
    """STL requirements on a trace; one verdict dict each (an empty window raises, naming
    ``what``)."""

def benchmark_model(
    times: npt.ArrayLike,
    throttle: npt.ArrayLike,
    brake: npt.ArrayLike,
    interpolation: str = "previous",
) -> Tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """The ARCH-COMP AT benchmark: ``(t, speed_mph, rpm, gear)`` on the 0.01 s grid."""

def falsify_local(
    vehicle: Vehicle,
    requirement: Optional[str],
    spec: Optional[str],
    instance: int,
    budget: int,
    seed: int,
    trials: Optional[int],
    threads: Optional[int],
    initial_samples: Optional[int],
    sigma0: Optional[float],
    population: Optional[int],
    bound_margin: Optional[float],
    corners: bool = True,
    all_points: bool = False,
) -> Dict[str, Any]:
    """One falsification search or a campaign, on threads."""

def falsify_trial(
    vehicle: Vehicle,
    requirement: Optional[str],
    spec: Optional[str],
    instance: int,
    budget: int,
    seed: int,
    trial: int,
    initial_samples: Optional[int],
    sigma0: Optional[float],
    population: Optional[int],
    bound_margin: Optional[float],
    corners: bool = True,
    all_points: bool = False,
) -> Dict[str, Any]:
    """One trial of a campaign (seed ``seed + trial``)."""

def campaign_from_trials(trials: Sequence[Mapping[str, Any]], wall_time_s: float) -> Dict[str, Any]:
    """The campaign statistics of trials run anywhere."""

def catalogue() -> Tuple[List[Tuple[str, str]], List[Tuple[str, str]], List[Tuple[str, str]]]:
    """Presets, manoeuvres and cycles: ``(name, description)`` lists."""

def requirement_names() -> List[str]:
    """The built-in requirement names."""

def signal_table() -> List[Tuple[str, str, str, bool]]:
    """The library's signal table: ``(name, unit, description, is a signals.csv column)``."""
