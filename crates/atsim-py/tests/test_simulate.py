"""`simulate` against the CLI's files, `simulate_many`, pickling, the Run API."""

import json
import pickle

import numpy as np
import pytest

import atsim


def read_csv(path):
    with open(path) as f:
        header = f.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return {h: data[:, i] for i, h in enumerate(header)}


CASES = [
    ("seed", ["--maneuver", "passing"], {"maneuver": "passing"}),
    ("sldemo", ["--maneuver", "passing"], {"maneuver": "passing"}),
    ("compact", ["--maneuver", "passing"], {"maneuver": "passing"}),
    ("compact", ["--cycle", "udds", "--duration", "120", "--sample-period", "0.01"], {"cycle": "udds", "duration": 120}),
]


@pytest.mark.parametrize("preset,flags,kwargs", CASES, ids=[f"{c[0]}-{c[2]}" for c in CASES])
def test_simulate_equals_the_cli_files(cli, tmp_path, preset, flags, kwargs):
    out = tmp_path / "out"
    cli("run", "--preset", preset, *flags, "--out", out, "--plots", "none")
    run = atsim.simulate(atsim.Vehicle.preset(preset), **kwargs)
    want = read_csv(out / "signals.csv")
    # The CLI adds the cycle's target speed (from the cycle file) to cycle runs' signals.csv.
    want.pop("target_speed_mps", None)
    assert list(run.signals) == list(want)
    for name, col in want.items():
        got = run.signals[name]
        assert got.shape == col.shape, name
        if name == "time_s":  # the CSV prints k * period without its last-bit noise
            np.testing.assert_allclose(got, col, rtol=0, atol=1e-9)
        else:
            np.testing.assert_array_equal(got, col, err_msg=name)
    shifts = read_csv(out / "shifts.csv")
    assert list(run.shifts) == list(shifts)
    for name, col in shifts.items():
        np.testing.assert_allclose(run.shifts[name], col, rtol=0, atol=1e-9, err_msg=name)
    summary = json.loads((out / "summary.json").read_text())
    got = dict(run.summary)
    for d in (summary, got):
        d.pop("wall_time_s")
        d.pop("outputs", None)
    assert got == summary


def test_gear_columns_are_integers_and_pandas_works():
    run = atsim.simulate("sldemo", duration=5)
    assert run.signals["gear"].dtype == np.int64
    assert run.signals["time_s"].dtype == np.float64
    df = run.to_pandas()
    assert list(df.columns) == list(run.signals)
    assert len(df) == 501
    assert len(run.to_pandas("shifts")) == run.summary["shift_count"]
    with pytest.raises(atsim.ParameterError, match="table = 'x'"):
        run.to_pandas("x")


def test_scenario_as_dict_text_and_path_agree(tmp_path):
    scenario = {
        "duration_s": 8.0,
        "throttle_pct": {"interpolation": "linear", "points": [[0, 20], [4, 100]]},
        "brake_nm": {"points": [[0, 0], [6, 500]]},
    }
    a = atsim.simulate("seed", scenario=scenario)
    text = (
        "duration_s = 8.0\n[throttle_pct]\ninterpolation = \"linear\"\npoints = [[0, 20], [4, 100]]\n"
        "[brake_nm]\npoints = [[0, 0], [6, 500]]\n"
    )
    b = atsim.simulate("seed", scenario=text)
    p = tmp_path / "s.toml"
    p.write_text(text)
    c = atsim.simulate("seed", scenario=p)
    d = atsim.simulate("seed", scenario=str(p))
    for r in (b, c, d):
        np.testing.assert_array_equal(a.signals["vehicle_speed_mps"], r.signals["vehicle_speed_mps"])
    assert c.summary["maneuver"] == str(p)


def test_cycle_as_arrays_equals_the_builtin():
    t = np.arange(0.0, 61.0)
    v = np.clip((t - 5) * 0.8, 0, 15.0)
    a = atsim.simulate("compact", cycle=(t, v))
    assert a.summary["duration_s"] == 60.0
    assert "trace" in a.summary
    with pytest.raises(atsim.ScenarioError):
        atsim.simulate("compact", cycle=(t, v[:-1]))
    with pytest.raises(atsim.ScenarioError, match="unknown cycle 'nope'"):
        atsim.simulate("compact", cycle="nope")


def test_simulate_many_equals_one_by_one():
    jobs = [
        {"vehicle": "sldemo", "maneuver": "passing"},
        {"vehicle": atsim.Vehicle.preset("seed"), "duration": 10},
        {"vehicle": "compact", "cycle": "udds", "duration": 100},
    ] * 2
    many = atsim.simulate_many(jobs, threads=2)
    for j, r in zip(jobs, many):
        j = dict(j)
        one = atsim.simulate(j.pop("vehicle"), **j)
        for k in one.signals:
            np.testing.assert_array_equal(one.signals[k], r.signals[k])
    with pytest.raises(atsim.ScenarioError, match=r"jobs\[1\]: unknown maneuver 'nope'"):
        atsim.simulate_many([{"vehicle": "seed"}, {"vehicle": "seed", "maneuver": "nope"}])
    with pytest.raises(atsim.ParameterError, match=r"jobs\[0\]: missing 'vehicle'"):
        atsim.simulate_many([{}])
    with pytest.raises(atsim.ParameterError, match="threads = 0"):
        atsim.simulate_many(jobs[:1], threads=0)


def test_vehicles_and_runs_pickle():
    car = atsim.Vehicle.preset("compact").with_params({"vehicle.mass_kg": 1234.5})
    back = pickle.loads(pickle.dumps(car))
    assert back == car
    assert back.to_toml() == car.to_toml()
    run = atsim.simulate(car, duration=3)
    r2 = pickle.loads(pickle.dumps(run))
    assert r2.summary == run.summary
    for k in run.signals:
        np.testing.assert_array_equal(r2.signals[k], run.signals[k])
    assert atsim.check(r2, ["AT1"]) == atsim.check(run, ["AT1"])


COUNTS = ("shift_count", "final_gear", "integrator_steps", "rejected_steps", "rhs_evaluations")


def test_figures_counts_are_ints_the_rest_floats():
    run = atsim.simulate("seed", maneuver="passing")
    figs = run.figures()
    assert figs["shift_count"] == run.summary["shift_count"] > 0
    for k, v in figs.items():
        assert type(v) is (int if k in COUNTS else float), (k, v)
        if k in run.summary:
            assert v == run.summary[k], k
    # The same figures after a pickle round trip (no native data behind the copy).
    assert pickle.loads(pickle.dumps(run)).figures() == figs
    assert set(COUNTS) <= set(figs)


def test_to_toml_round_trips_and_preset_show_matches(cli, tmp_path):
    for name in atsim.presets():
        car = atsim.Vehicle.preset(name)
        assert car.to_toml() == cli("preset", "show", name)
        assert atsim.Vehicle.from_toml(car.to_toml()) == car
        p = tmp_path / f"{name}.toml"
        p.write_text(car.to_toml())
        assert atsim.Vehicle.from_toml(p) == car
    assert atsim.Vehicle.preset("seed").to_dict()["gearbox"]["ratios"][0] > 1


def test_help_is_useful():
    for f in (atsim.simulate, atsim.simulate_many, atsim.check, atsim.falsify, atsim.sweep,
              atsim.benchmark_model, atsim.Vehicle.with_params, atsim.Vehicle.preset):
        assert f.__doc__ and len(f.__doc__) > 40, f


def test_to_polars():
    pl = pytest.importorskip("polars")
    run = atsim.simulate("sldemo", duration=2)
    df = run.to_polars()
    assert isinstance(df, pl.DataFrame)
    assert df.columns == list(run.signals)
    np.testing.assert_array_equal(df["engine_speed_rpm"].to_numpy(), run.signals["engine_speed_rpm"])


def test_the_signal_table_names_the_columns_and_every_name_checks():
    table = atsim.signals()
    cols = [n for n, v in table.items() if v["column"]]
    run = atsim.simulate("seed", duration=2)
    assert list(run.signals) == cols
    assert list(run.to_pandas().columns) == cols
    assert all(v["unit"] and v["description"] for v in table.values())
    assert "wheel_slip" in cols and np.any(run.signals["wheel_slip"] != 0)
    assert [n for n in table if n not in cols] == ["speed_mph", "rpm"]
    for name in table:
        if name != "time_s":  # a trace's time axis, not a signal
            (r,) = atsim.check(run, spec=f"always ({name} < 1e12)")
            assert np.isfinite(r["robustness"]), name
