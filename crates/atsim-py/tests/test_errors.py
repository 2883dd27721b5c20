"""Bad input from Python raises clear exceptions with the CLI's messages."""

import math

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
