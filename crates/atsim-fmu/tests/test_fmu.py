"""The FMUs that `atsim fmu` writes (FMI 3.0 and 2.0), through FMPy: validation, simulation
against `atsim run`, rollback and bad inputs. Run by scripts/test (ATSIM_BIN: the `atsim` that
cargo built)."""

import csv
import math
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
from fmpy.fmi2 import fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE
from fmpy.fmi2 import fmi2StepFinishedTYPE
from fmpy.fmi3 import FMU3Slave, fmi3Error
from fmpy.validation import validate_fmu

ATSIM = os.environ.get("ATSIM_BIN", "atsim")

# The benchmark's passing manoeuvre (atsim's `passing`): throttle %, linear between points.
PASSING = [(0.0, 60.0), (14.9, 40.0), (15.0, 100.0), (100.0, 0.0)]


def atsim(*args):
    r = subprocess.run([ATSIM, *args], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    return r


@pytest.fixture(scope="module", params=["3", "2"], ids=["fmi3", "fmi2"])
def fmu(request, tmp_path_factory):
    path = tmp_path_factory.mktemp("fmu") / f"seed{request.param}.fmu"
    atsim("fmu", "--preset", "seed", "--fmi-version", request.param, "--out", str(path))
    return path



def throttle_at(t):
    for (t0, u0), (t1, u1) in zip(PASSING, PASSING[1:]):
        if t0 <= t <= t1:
            return u0 + (t - t0) / (t1 - t0) * (u1 - u0)
    return PASSING[-1][1]


def read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def run_atsim(tmp_path, args):
    out = tmp_path / "run"
    # The FMU integrates the fast modes as states (see simulation::cosim): its reference is the
    # full model.
    atsim("run", *args, "--fast-modes", "full", "--format", "csv", "--plots", "none",
          "--out", str(out))
    signals = read_csv(out / "signals.csv")
    t = np.array([float(r["time_s"]) for r in signals])
    v = np.array([float(r["vehicle_speed_mps"]) for r in signals])
    shifts = [
        (float(r["time_s"]), int(r["from_gear"]), int(r["to_gear"]))
        for r in read_csv(out / "shifts.csv")
    ]
    return t, v, shifts


def sampled_scenario(path, h, duration, throttle):
    """The inputs as the master feeds them: sampled at t = k h and held."""
    n = int(round(duration / h))
    pts = ", ".join(f"[{k * h:.10g}, {throttle(k * h):.17g}]" for k in range(n))
    path.write_text(
        f'duration_s = {duration}\n[throttle_pct]\ninterpolation = "previous"\npoints = [{pts}]\n'
    )
    return path


def run_fmu(fmu, h, duration, throttle):
    times = np.arange(0.0, duration + h / 2, h)
    signal = np.array(
        [(t, throttle(t)) for t in times], dtype=[("time", np.float64), ("throttle_pct", np.float64)]
    )
    r = simulate_fmu(
        str(fmu),
        start_time=0.0,
        stop_time=duration,
        output_interval=h,
        input=signal,
        output=["vehicle_speed_mps", "gear", "shift_count", "last_shift_time_s"],
    )
    # Shifts: where shift_count rises, with the time the FMU reports for it.
    shifts, count = [], 0
    for row in r:
        if row["shift_count"] > count:
            count = row["shift_count"]
            shifts.append(row["last_shift_time_s"])
    return r["time"], r["vehicle_speed_mps"], shifts


def assert_same(fmu_run, ref, h):
    t, v, shifts = fmu_run
    t_ref, v_ref, shifts_ref = ref
    assert len(shifts_ref) >= 3
    assert len(shifts) == len(shifts_ref), (shifts, shifts_ref)
    for a, b in zip(shifts, shifts_ref):
        assert abs(a - b[0]) < 1e-9, (shifts, shifts_ref)
    # Speeds at every communication point (the reference samples every 0.01 s).
    idx = np.rint(t / 0.01).astype(int)
    assert np.allclose(t_ref[idx], t, atol=1e-9)
    err = np.abs(v - v_ref[idx]) / np.maximum(np.abs(v_ref[idx]), 1.0)
    assert err.max() <= 1e-3, f"h = {h}: largest relative speed error {err.max():.2e}"


def test_validation_passes_without_errors_or_warnings(fmu):
    assert validate_fmu(str(fmu)) == []
    md = read_model_description(str(fmu))
    assert md.coSimulation.canGetAndSetFMUstate
    names = {v.name: v for v in md.modelVariables}
    for n in ["throttle_pct", "brake_nm", "grade_pct", "gear_command", "vehicle_speed_mps",
              "engine_speed_rad_s", "turbine_speed_rad_s", "gear", "engine_torque_nm",
              "turbine_torque_nm", "traction_torque_nm", "acceleration_mps2",
              "fuel_rate_kg_s", "shift_phase", "mass_kg", "road_load_scale",
              "final_drive_ratio", "shift_speed_scale", "solver_rtol"]:
        assert n in names, n
    assert names["engine_speed_rad_s"].unit == "rad/s"
    assert names["mass_kg"].variability == "tunable"
    assert names["mass_kg"].start not in (None, "")
    # The inputs state the ranges the FMU accepts (the brake's is a scenario file's).
    for n, lo, hi in [("throttle_pct", 0, 100), ("brake_nm", 0, 1e5), ("grade_pct", -100, 100)]:
        assert (float(names[n].min), float(names[n].max)) == (lo, hi), n


@pytest.mark.parametrize("h", [0.01, 0.1])
def test_passing_equals_atsim_run_of_the_sampled_inputs(fmu, tmp_path, h):
    sc = sampled_scenario(tmp_path / "sampled.toml", h, 30.0, throttle_at)
    ref = run_atsim(tmp_path, ["--scenario", str(sc)])
    assert_same(run_fmu(fmu, h, 30.0, throttle_at), ref, h)


def test_passing_at_a_hundredth_equals_atsim_run_of_the_manoeuvre(fmu, tmp_path):
    ref = run_atsim(tmp_path, ["--maneuver", "passing"])
    assert_same(run_fmu(fmu, 0.01, 30.0, throttle_at), ref, 0.01)


@pytest.mark.parametrize("h", [0.01, 0.1])
def test_full_throttle_equals_atsim_run(fmu, tmp_path, h):
    ref = run_atsim(tmp_path, ["--maneuver", "full-throttle"])
    assert_same(run_fmu(fmu, h, 30.0, lambda t: 100.0), ref, h)


class Slave:
    """FMPy's FMU3Slave or FMU2Slave behind one interface, logging `(status, message,
    category)` into `log`; `logging_on` is the instantiation's `loggingOn`."""

    def __init__(self, fmu, tmp_path, log, logging_on=True):
        md = read_model_description(str(fmu))
        unzipdir = extract(str(fmu), unzipdir=str(tmp_path / "unzipped"))
        self.v3 = md.fmiVersion == "3.0"
        kw = dict(guid=md.guid, unzipDirectory=unzipdir,
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName="atsim")
        if self.v3:
            self.s = FMU3Slave(**kw)
            self.s.instantiate(
                loggingOn=logging_on,
                logMessage=lambda env, status, category, message: log.append(
                    (status, message.decode(), category.decode())),
            )
        else:
            self.s = FMU2Slave(**kw)
            self.callbacks = fmi2CallbackFunctions()
            self.callbacks.logger = fmi2CallbackLoggerTYPE(
                lambda env, name, status, category, message: log.append(
                    (status, message.decode().replace("%%", "%"), category.decode())))
            self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(0)
            self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(0)
            self.callbacks.stepFinished = fmi2StepFinishedTYPE(0)
            self.s.instantiate(callbacks=self.callbacks, loggingOn=logging_on)
        self.vr = {v.name: v.valueReference for v in md.modelVariables}

    def init(self, **start):
        if self.v3:
            self.s.enterInitializationMode(startTime=0.0)
        else:
            self.s.setupExperiment(startTime=0.0)
            self.s.enterInitializationMode()
        for k, v in start.items():
            self.set(k, v)
        self.s.exitInitializationMode()

    def set(self, name, value):
        if name == "gear_command":
            (self.s.setInt32 if self.v3 else self.s.setInteger)([self.vr[name]], [value])
        else:
            (self.s.setFloat64 if self.v3 else self.s.setReal)([self.vr[name]], [value])

    def get(self, name):
        return (self.s.getFloat64 if self.v3 else self.s.getReal)([self.vr[name]])[0]

    def __getattr__(self, name):
        return getattr(self.s, name)


def test_bad_inputs_give_the_error_status_with_a_message(fmu, tmp_path):
    log = []
    s = Slave(fmu, tmp_path, log)
    s.init()
    for name, value, text in [
        ("throttle_pct", math.nan, "throttle_pct = NaN"),
        ("throttle_pct", 120.0, "throttle_pct = 120: must be a number in 0..=100 %"),
        ("brake_nm", -10.0, "brake_nm = -10"),
        ("brake_nm", 1e6, "brake_nm = 1000000: must be a number in 0..=1e5 N m"),
        ("grade_pct", math.inf, "grade_pct = inf"),
        ("mass_kg", -1.0, "mass_kg"),
        ("mass_kg", math.nan, "mass_kg = NaN"),
        ("shift_speed_scale", 1e6, "shift_speed_scale = 1000000: must be a finite number in 0.1..=10"),
        ("gear_command", 9, "gear_command = 9"),
    ]:
        with pytest.raises(FMICallException) as e:
            s.set(name, value)
        assert e.value.status == fmi3Error  # 3 in both versions
        assert log[-1][0] == fmi3Error
        assert text in log[-1][1], log
    # The instance still works: the bad values were refused, not taken.
    s.set("throttle_pct", 50.0)
    s.doStep(0.0, 1.0)
    assert s.get("vehicle_speed_mps") > 0.5
    assert s.get("throttle_pct") == 50.0
    s.terminate()
    s.freeInstance()


def test_errors_reach_the_logger_with_debug_logging_off(fmu, tmp_path):
    # loggingOn switches debug logging only: an error is logged all the same, in the category
    # modelDescription.xml declares, also after fmi*SetDebugLogging(False).
    log = []
    s = Slave(fmu, tmp_path, log, logging_on=False)
    s.init()
    for off in (False, True):
        if off:
            s.setDebugLogging(False, [])
        with pytest.raises(FMICallException):
            s.set("mass_kg", -1.0)
        assert log[-1][0] == fmi3Error, log
        assert "mass_kg = -1" in log[-1][1], log
        assert log[-1][2] == "logStatusError", log
    s.terminate()
    s.freeInstance()


def test_fmpy_shows_a_refused_start_value_without_debug_logging(fmu, capsys):
    # FMPy's simulate_fmu (debug_logging=False by default) prints what the FMU logs.
    with pytest.raises(Exception):
        simulate_fmu(str(fmu), stop_time=1.0, output_interval=0.5,
                     start_values={"mass_kg": -1.0})
    out = capsys.readouterr().out
    assert "[ERROR]" in out and "mass_kg = -1" in out, out


def test_state_rollback_and_tuning(fmu, tmp_path):
    s = Slave(fmu, tmp_path, [])
    s.init(throttle_pct=100.0)
    s.doStep(0.0, 3.0)
    state = s.getFMUState() if s.v3 else s.getFMUstate()
    s.doStep(3.0, 2.0)
    v5 = s.get("vehicle_speed_mps")
    (s.setFMUState if s.v3 else s.setFMUstate)(state)
    for k in range(20):
        s.doStep(3.0 + 0.1 * k, 0.1)
    assert abs(s.get("vehicle_speed_mps") - v5) <= 1e-3 * v5
    (s.setFMUState if s.v3 else s.setFMUstate)(state)
    s.set("mass_kg", 2.0 * s.get("mass_kg"))
    s.doStep(3.0, 2.0)
    assert s.get("vehicle_speed_mps") < v5
    (s.freeFMUState if s.v3 else s.freeFMUstate)(state)
    s.terminate()
    s.freeInstance()


def test_an_external_gear_command_holds_the_gear(fmu):
    r = simulate_fmu(
        str(fmu),
        stop_time=10.0,
        output_interval=0.1,
        start_values={"throttle_pct": 100.0, "gear_command": 2},
        output=["gear", "vehicle_speed_mps"],
    )
    assert set(r["gear"][20:]) == {2}
    assert r["vehicle_speed_mps"][-1] > 10.0


def test_a_stop_time_before_the_start_or_past_a_day_is_refused(fmu):
    for start, stop, text in [(10.0, 5.0, "stopTime 5 s"), (0.0, 1e5, "stopTime 100000 s")]:
        log = []
        with pytest.raises(FMICallException):
            simulate_fmu(str(fmu), start_time=start, stop_time=stop, output_interval=1.0,
                         debug_logging=True, logger=lambda *a: log.append(a[-1]))
        assert any(text in (m.decode() if isinstance(m, bytes) else str(m)) for m in log), log
