"""Bad input from Python raises clear exceptions with the CLI's messages."""

import json
import math
import os

import numpy as np
import pytest

import atsim


def test_with_params_validates_as_a_file(tmp_path):
    car = atsim.Vehicle.preset("seed")
    with pytest.raises(atsim.ParameterError) as e:
        car.with_params({"gearbox.ratios[1]": 0})
    assert str(e.value) == "gearbox.ratios[1] = 0: must be a finite number greater than 0"
    # The same message as the file says it.
    assert atsim.Vehicle.from_toml(car.with_params({}).to_toml()) == car
    with pytest.raises(atsim.ParameterError, match=r"vehicle.mass_kg = NaN: must be a finite number greater than 0"):
        car.with_params({"vehicle.mass_kg": math.nan})
    with pytest.raises(atsim.ParameterError, match=r"vehicle.mass = 1: .*unknown field `mass`"):
        car.with_params({"vehicle.mass": 1})
    with pytest.raises(atsim.ParameterError, match=r"unknown key `vehicel`"):
        car.with_params({"vehicel.mass_kg": 1})
    with pytest.raises(atsim.ParameterError, match=r'vehicle.mass_kg = "heavy": invalid type'):
        car.with_params({"vehicle.mass_kg": "heavy"})
    with pytest.raises(atsim.ParameterError, match="cannot be a vehicle or scenario value"):
        car.with_params({"vehicle.mass_kg": object()})
    with pytest.raises(atsim.ParameterError, match="out of range"):
        car.with_params({"gearbox.ratios[12]": 1.0})
    ok = car.with_params({"vehicle.mass_kg": np.float64(1500), "gearbox.ratios": np.array([3.0, 2.0, 1.4, 1.0])})
    assert ok.to_dict()["vehicle"]["mass_kg"] == 1500


def test_file_and_name_errors():
    with pytest.raises(atsim.ParameterError, match="unknown preset 'nope'; valid presets: seed, sldemo, compact"):
        atsim.Vehicle.preset("nope")
    # Before: TypeError "'int' object is not an instance of 'str'", naming no argument.
    with pytest.raises(TypeError, match=r"name = 3: must be a preset name, a str \(got int\)"):
        atsim.Vehicle.preset(3)
    with pytest.raises(atsim.ParameterError, match="cannot read vehicle file 'missing.toml'"):
        atsim.Vehicle.from_toml("missing.toml")
    with pytest.raises(atsim.ParameterError, match=r"<vehicle string>:1:\d+"):
        atsim.Vehicle.from_toml("name = [\n")
    with pytest.raises(atsim.ScenarioError, match="unknown maneuver 'x'; valid maneuvers:"):
        atsim.simulate("seed", maneuver="x")
    with pytest.raises(atsim.ParameterError, match="sample_period = 0: must be a finite number greater than 0"):
        atsim.simulate("seed", sample_period=0)
    with pytest.raises(atsim.ParameterError, match="duration = NaN: must be a finite number greater than 0"):
        atsim.simulate("seed", duration=float("nan"))
    with pytest.raises(atsim.ParameterError, match="at most one of"):
        atsim.simulate("seed", maneuver="passing", cycle="udds")
    assert issubclass(atsim.ParameterError, atsim.AtsimError)
    assert issubclass(atsim.SweepError, atsim.AtsimError)


def test_dict_scenario_with_unsorted_points():
    s = {"duration_s": 10, "throttle_pct": {"points": [[0, 10], [5, 30], [3, 50]]}}
    with pytest.raises(atsim.ScenarioError) as e:
        atsim.simulate("seed", scenario=s)
    assert str(e.value) == (
        "scenario: throttle_pct.points[2] = [3, 50]: times must be strictly increasing, "
        "but 3 does not come after 5"
    )
    with pytest.raises(atsim.ScenarioError, match="throttle must lie within 0..100"):
        atsim.simulate("seed", scenario={"duration_s": 1, "throttle_pct": {"points": [[0, 120]]}})
    with pytest.raises(atsim.ScenarioError, match="unknown field `throttle`"):
        atsim.simulate("seed", scenario={"duration_s": 1, "throttle": {"points": [[0, 1]]}})


def test_benchmark_model_bad_inputs():
    t = np.array([0.0, 10.0, 20.0])
    with pytest.raises(atsim.ScenarioError, match=r"throttle_pct.points\[1\] = NaN: value must be a finite number"):
        atsim.benchmark_model(t, [0, math.nan, 0], [0, 0, 0])
    with pytest.raises(atsim.ScenarioError, match="brake torque must be >= 0"):
        atsim.benchmark_model(t, [0, 0, 0], [0, -1, 0])
    with pytest.raises(atsim.ScenarioError, match="must have one sample per time"):
        atsim.benchmark_model(t, [0, 0], [0, 0, 0])
    # The times are named as the caller gave them (before: "duration_s = 0", a field of no
    # argument, for times [0] or [1, 0]).
    with pytest.raises(atsim.ScenarioError, match=r"^times\[1\] = 0: times must be strictly increasing, but 0 does not come after 1$"):
        atsim.benchmark_model([1, 0], [0, 0], [0, 0])
    with pytest.raises(atsim.ScenarioError, match=r"^times\[0\] = 0: the last time must be after 0 s"):
        atsim.benchmark_model([0], [0], [0])
    with pytest.raises(atsim.ParameterError, match="interpolation = 'cubic'"):
        atsim.benchmark_model(t, [0, 0, 0], [0, 0, 0], interpolation="cubic")


def test_check_bad_inputs():
    with pytest.raises(atsim.RequirementError, match="needs a 'time_s' array"):
        atsim.check({"speed": [1, 2]}, spec="always (speed < 3)")
    with pytest.raises(atsim.RequirementError, match=r"time_s\[1\] = 0: times must be strictly increasing"):
        atsim.check({"time_s": [0, 0], "speed": [1, 2]}, spec="always (speed < 3)")
    with pytest.raises(atsim.RequirementError, match=r"trace: speed\[1\] = NaN: must be a finite number"):
        atsim.check({"time_s": [0, 1], "speed": [1, math.nan]}, spec="always (speed < 3)")
    with pytest.raises(atsim.RequirementError, match="spec 'always \\(speed < '"):
        atsim.check({"time_s": [0, 1], "speed": [1, 2]}, spec="always (speed < ")
    with pytest.raises(atsim.RequirementError, match="AT9"):
        atsim.check({"time_s": [0, 1], "speed": [1, 2]}, ["AT9"])
    with pytest.raises(atsim.RequirementError, match="nothing to check"):
        atsim.check({"time_s": [0, 1], "speed": [1, 2]})


def test_errors_are_value_errors():
    # `except ValueError` catches every bad input, as for any Python library.
    assert issubclass(atsim.AtsimError, ValueError)
    with pytest.raises(ValueError, match="unknown preset 'nope'"):
        atsim.Vehicle.preset("nope")


def test_a_vehicle_file_with_a_base_loads_as_the_cli_reads_it(tmp_path, cli):
    car = tmp_path / "car.toml"
    car.write_text('base = "compact"\n[vehicle]\nmass_kg = 1450\n')
    light = tmp_path / "sub" / "light.toml"
    light.parent.mkdir()
    light.write_text('base = "../car.toml"\n[gearbox]\nfinal_drive_ratio = 4.1\n')
    expected = atsim.Vehicle.preset("compact").with_params({"vehicle.mass_kg": 1450})
    assert atsim.Vehicle.from_toml(car) == expected
    assert atsim.Vehicle.from_toml(str(car)) == expected
    assert atsim.Vehicle.from_toml('base = "compact"\n[vehicle]\nmass_kg = 1450\n') == expected
    assert atsim.Vehicle.from_toml(light) == expected.with_params({"gearbox.final_drive_ratio": 4.1})
    # The same run as the CLI's of the file.
    run = atsim.simulate(atsim.Vehicle.from_toml(light), duration=5)
    cli("run", "--vehicle", light, "--duration", 5, "--format", "csv", "--plots", "none", "--out", tmp_path / "out")
    assert run.summary["distance_m"] == json.loads((tmp_path / "out" / "summary.json").read_text())["distance_m"]
    loop = tmp_path / "loop.toml"
    loop.write_text('base = "loop.toml"\n')
    with pytest.raises(atsim.ParameterError, match=r'loop.toml: base = "loop.toml": names the file itself'):
        atsim.Vehicle.from_toml(loop)
    with pytest.raises(atsim.ParameterError, match=r"base = \"nope\": unknown preset 'nope'; valid presets: seed, sldemo, compact"):
        atsim.Vehicle.from_toml('base = "nope"\n')
    with pytest.raises(atsim.ParameterError, match=r"cannot read vehicle file '.*missing.toml'"):
        atsim.Vehicle.from_toml('base = "missing.toml"\n')


def test_not_a_regular_file_is_refused_without_reading(tmp_path):
    fifo = tmp_path / "car.fifo"
    os.mkfifo(fifo)
    # Reading a FIFO with no writer would block for ever.
    with pytest.raises(atsim.ParameterError, match="not a regular file"):
        atsim.Vehicle.from_toml(fifo)
    with pytest.raises(atsim.ParameterError, match="not a regular file"):
        atsim.Vehicle.from_toml(str(tmp_path))


def test_thread_counts_and_options_name_the_argument():
    job = [{"vehicle": "seed", "duration": 1}]
    with pytest.raises(atsim.ParameterError, match="threads = -1: must be at least 1 and at most 1024"):
        atsim.simulate_many(job, threads=-1)
    with pytest.raises(atsim.ParameterError, match="threads = 1000000: must be at least 1 and at most 1024"):
        atsim.simulate_many(job, threads=10**6)
    with pytest.raises(atsim.ParameterError, match=r"jobs\[0\]: unknown argument 'foo'; expected one of vehicle, maneuver"):
        atsim.simulate_many([{"vehicle": "seed", "foo": 1}])
    with pytest.raises(atsim.ScenarioError, match="cannot read scenario file 'missing_scenario.toml'"):
        atsim.simulate("seed", scenario="missing_scenario.toml")
    # A bad count raises before any work is shipped (sweep's threads=0 was a row per chunk,
    # each with the native pool's error, and fleet's threads=2.5 a TypeError from a chunk).
    for bad in (0, -1, 2.5, "2", True, 10**6):
        for call in (
            lambda: atsim.sweep("seed", [{}], ["passing"], threads=bad, progress=False),
            lambda: atsim.fleet("no-such-file.csv", threads=bad, progress=False),
        ):
            with pytest.raises(atsim.ParameterError, match=f"threads = {bad!r}: must be a whole number at least 1 and at most 1024"):
                call()
    with pytest.raises(atsim.ParameterError, match="chunk_size = 2.5: must be a whole number at least 1"):
        atsim.sweep("seed", [{}], ["passing"], chunk_size=2.5, progress=False)
    with pytest.raises(atsim.SweepError, match="backend = 'ray': client must be None or a Ray address"):
        atsim.sweep("seed", [{}], ["passing"], backend="ray", client=object(), progress=False)


def test_a_wrong_type_names_the_argument():
    # Before: "must be real number, not str" and "'int' object is not an instance of 'str'",
    # naming no argument.
    for kw, text in [
        ({"sample_period": "0.1"}, r"sample_period = '0.1': must be a number \(got str\)"),
        ({"duration": [5]}, r"duration = \[5\]: must be a number \(got list\)"),
        ({"maneuver": 3}, r"maneuver = 3: must be a manoeuvre name, a str \(got int\)"),
    ]:
        with pytest.raises(TypeError, match=text):
            atsim.simulate("seed", **kw)
    # numpy numbers are numbers.
    assert atsim.simulate("seed", duration=np.float64(1.0), sample_period=np.float32(0.5)).summary


def test_falsify_counts_name_the_argument():
    for kw, text in [
        ({"budget": -1}, "budget = -1: must be a whole number >= 0"),
        ({"seed": -1}, "seed = -1: must be a whole number >= 0"),
        ({"trials": -3}, "trials = -3: must be a whole number >= 0"),
        ({"population": 2.5}, "population = 2.5: must be a whole number >= 0"),
        ({"initial_samples": -1}, "initial_samples = -1: must be a whole number >= 0"),
        ({"instance": -1}, "instance = -1: must be a whole number >= 0"),
    ]:
        with pytest.raises(atsim.ParameterError, match=text):
            atsim.falsify(requirement="AT1", **kw)
    # Before: the search ran its initial samples, then "optimiser: population size must be in
    # 2..=1048576, got 0".
    for p in (0, 1):
        with pytest.raises(atsim.ParameterError, match=f"^population = {p}: must lie within 2..=1048576$"):
            atsim.falsify(spec="always[0,30] (speed_mph < 1000)", budget=50, population=p)
    # numpy integers are whole numbers too.
    assert atsim.falsify(requirement="AT1", budget=np.int64(2), seed=np.int64(3))["simulations"] >= 1


def test_cycle_array_errors_name_the_index():
    # Before: "cycle:4:1: time_s = 2: ...", a line of a CSV file the user never wrote.
    t = np.array([0.0, 1.0, 2.0, 2.0])
    v = np.array([0.0, 1.0, 2.0, 3.0])
    with pytest.raises(atsim.ScenarioError) as e:
        atsim.simulate("compact", cycle=(t, v))
    assert str(e.value) == (
        "cycle: time_s[3] = 2: times must be strictly increasing (the one before is 2)"
    )
    v = np.array([0.0, 1.0, 200.0, 3.0])
    with pytest.raises(atsim.ScenarioError, match=r"^cycle: speed_mps\[2\] = 200: must lie within 0\.\.="):
        atsim.simulate("compact", cycle=(np.arange(4.0), v))
    with pytest.raises(atsim.ScenarioError, match=r"^cycle: time_s\[1\] = NaN: must be a finite number$"):
        atsim.simulate("compact", cycle=(np.array([0.0, np.nan]), np.zeros(2)))


def test_cycle_arrays_and_files_are_checked_before_reading(tmp_path):
    fifo = tmp_path / "cycle.csv"
    os.mkfifo(fifo)
    with pytest.raises(atsim.ScenarioError, match="cannot read cycle file .*: not a regular file"):
        atsim.simulate("compact", cycle=str(fifo))
    with pytest.raises(atsim.ScenarioError, match=r"cycle time_s: must be one-dimensional, has shape \(2, 2\)"):
        atsim.simulate("compact", cycle=(np.zeros((2, 2)), np.zeros((2, 2))))
    with pytest.raises(TypeError, match="duration = True: must be a number, not a bool"):
        atsim.simulate("seed", duration=True)
    with pytest.raises(TypeError, match="sample_period = False: must be a number, not a bool"):
        atsim.simulate("seed", sample_period=False)


def test_a_fleet_file_that_is_a_fifo_is_refused(tmp_path):
    fifo = tmp_path / "cars.csv"
    os.mkfifo(fifo)
    with pytest.raises(atsim.ParameterError, match="cannot read Test Car List .*: not a regular file"):
        atsim.fleet(fifo, progress=False)
    with pytest.raises(atsim.ParameterError, match="cannot read Test Car List .*: not a regular file"):
        atsim.fleet(tmp_path, progress=False)
