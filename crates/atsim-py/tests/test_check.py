"""`check` on runs and outside traces against `atsim check`, `benchmark_model` against the
`sldemo` preset, and the benchmark function with psy-taliro and rtamt."""

import json

import numpy as np
import pytest

import atsim


def verdicts(out):
    return {r["name"]: r for r in json.loads(out)["requirements"]}


def test_check_run_equals_atsim_check(cli):
    run = atsim.simulate("sldemo", maneuver="passing")
    got = {r["name"]: r for r in atsim.check(run, ["all"], spec="always (gear <= 4)")}
    want = verdicts(cli("check", "--preset", "sldemo", "--requirements", "all", "--spec", "always (gear <= 4)", "--json"))
    assert set(got) == set(want)
    for name, w in want.items():
        g = got[name]
        rob = w["robustness"]
        rob = {"inf": np.inf, "-inf": -np.inf}.get(rob, rob) if isinstance(rob, str) else rob
        assert g["robustness"] == rob, name
        assert g["holds"] == w["holds"], name
        assert g["formula"] == w["formula"], name
        if w["decisive_time_s"] is None:
            assert g["decisive_time_s"] is None
        else:
            assert abs(g["decisive_time_s"] - w["decisive_time_s"]) < 1e-9


def test_check_outside_trace_equals_atsim_check_trace(cli, tmp_path):
    # A trace no atsim run made: a measured-looking speed and pressure.
    t = np.round(np.arange(0, 20.0001, 0.05), 10)
    speed_mph = 60 + 40 * np.sin(t / 3.0)
    rpm = 2000 + 1500 * np.cos(t / 2.0)
    pressure = 3 + np.sin(t)
    trace = {"time_s": t, "speed_mph": speed_mph, "rpm": rpm, "pressure_bar": pressure}
    path = tmp_path / "trace.csv"
    with open(path, "w") as f:
        f.write("time_s,speed_mph,rpm,pressure_bar\n")
        for row in zip(t, speed_mph, rpm, pressure):
            f.write(",".join(repr(float(x)) for x in row) + "\n")
    specs = ["always[0,10] (pressure_bar < 4.5)", "eventually[0,5] (speed_mph > 95 and rpm < 3000)"]
    got = {r["name"]: r for r in atsim.check(trace, ["AT1", "AT2"], spec=specs)}
    args = ["check", "--trace", path, "--requirements", "AT1,AT2", "--json"]
    for s in specs:
        args += ["--spec", s]
    want = verdicts(cli(*args))
    assert set(got) == {"AT1", "AT2", "spec1", "spec2"} == set(want)
    for name, w in want.items():
        assert got[name]["robustness"] == w["robustness"], name
        assert got[name]["holds"] == w["holds"], name


def test_signals_csv_as_trace_checks_like_the_run(cli, tmp_path):
    out = tmp_path / "o"
    cli("run", "--preset", "sldemo", "--out", out, "--plots", "none")
    via_file = verdicts(cli("check", "--trace", out / "signals.csv", "--requirements", "AT1,AT6abc", "--json"))
    run = atsim.simulate("sldemo")
    via_py = {r["name"]: r for r in atsim.check(run, ["AT1", "AT6abc"])}
    for name in via_file:
        assert via_py[name]["robustness"] == via_file[name]["robustness"]


def passing_inputs():
    """The `passing` manoeuvre's inputs as sampled benchmark signals (throttle %, brake lbf ft)."""
    times = np.array([0.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0])
    throttle = np.array([60.0, 55.0, 40.0, 100.0, 100.0, 30.0, 30.0])
    brake = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 150.0, 150.0])
    return times, throttle, brake


@pytest.mark.parametrize("interp", ["previous", "linear"])
def test_benchmark_model_equals_the_sldemo_preset(interp):
    times, throttle, brake = passing_inputs()
    t, speed_mph, rpm, gear = atsim.benchmark_model(times, throttle, brake, interpolation=interp)
    scenario = {
        "duration_s": 30.0,
        "throttle_pct": {"interpolation": interp, "points": [[a, b] for a, b in zip(times, throttle)]},
        "brake_nm": {
            "interpolation": interp,
            "points": [[a, b * 1.3558179483314004] for a, b in zip(times, brake)],
        },
    }
    run = atsim.simulate("sldemo", scenario=scenario)
    s = run.signals
    assert len(t) == 3001
    np.testing.assert_allclose(t, np.arange(3001) * 0.01, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(t, s["time_s"])
    np.testing.assert_array_equal(speed_mph, s["vehicle_speed_mps"] / 0.44704)
    np.testing.assert_array_equal(rpm, s["engine_speed_rpm"])
    np.testing.assert_array_equal(gear, s["gear"])
    # A window that starts later: the same samples from times[0] on.
    t2, v2, _, _ = atsim.benchmark_model(times[1:] , throttle[1:], brake[1:], interp)
    assert t2[0] == pytest.approx(5.0) and t2[-1] == pytest.approx(30.0)


def test_benchmark_model_with_rtamt():
    rtamt = pytest.importorskip("rtamt")
    times, throttle, brake = passing_inputs()
    t, speed_mph, rpm, gear = atsim.benchmark_model(times, throttle, brake)
    spec = rtamt.StlDiscreteTimeSpecification()
    spec.declare_var("speed", "float")
    spec.spec = "always[0:2000] (speed < 120)"  # 20 s at 0.01 s per step
    spec.parse()
    rob = spec.evaluate({"time": list(range(len(t))), "speed": speed_mph.tolist()})
    ours = atsim.check({"time_s": t, "speed_mph": speed_mph}, ["AT1"])[0]["robustness"]
    assert rob[0][1] == pytest.approx(ours, abs=1e-9)


def test_benchmark_model_with_psy_taliro():
    staliro = pytest.importorskip("staliro")
    from staliro.optimizers import UniformRandom
    from staliro.specifications import rtamt as staliro_rtamt

    @staliro.blackbox(step_size=0.1)
    def model(inputs):
        times = np.array(sorted(inputs.times))
        # psy-taliro's default (pchip) signals may leave the control points' range a little.
        throttle = np.clip([inputs.times[x]["throttle"] for x in times], 0, 100)
        brake = np.clip([inputs.times[x]["brake"] for x in times], 0, 325)
        t, speed_mph, rpm, gear = atsim.benchmark_model(times, throttle, brake)
        return staliro.Trace(times=t.tolist(), states=[{"speed": v, "rpm": r} for v, r in zip(speed_mph, rpm)])

    spec = staliro_rtamt.parse_dense("always[0,20] (speed < 120)")
    options = staliro.TestOptions(
        tspan=(0, 30),
        iterations=4,
        signals={
            "throttle": staliro.SignalInput(control_points=[(0, 100)] * 7),
            "brake": staliro.SignalInput(control_points=[(0, 325)] * 7),
        },
    )
    runs = staliro.test(model, spec, UniformRandom(), options)
    costs = [e.cost for e in runs[0].evaluations]
    assert len(costs) == 4
    assert all(np.isfinite(c) for c in costs)


def test_falsify_equals_atsim_falsify(cli, tmp_path):
    out = tmp_path / "f"
    want = json.loads(cli("falsify", "--preset", "sldemo", "--requirement", "AT2", "--budget", "40", "--seed", "3", "--out", out, "--json"))
    got = atsim.falsify(requirement="AT2", budget=40, seed=3, jobs=2)
    for k in ("falsified", "robustness", "simulations", "simulations_run", "generations", "restarts"):
        assert got[k] == want[k], k
    assert got["best_point"] == want["input"]["unit_point"]
    for k in ("times_s", "throttle_pct", "brake_lbf_ft", "interpolation"):
        assert got["input"][k] == want["input"][k], k
    campaign = atsim.falsify(requirement="AT2", budget=20, seed=3, trials=2)
    assert campaign["trials"] == 2 and len(campaign["per_trial"]) == 2
    assert campaign["per_trial"][0]["robustness"] == atsim.falsify(requirement="AT2", budget=20, seed=3)["robustness"]
    with pytest.raises(atsim.RequirementError, match="spec 'always speed < 1'"):
        atsim.falsify(spec="always speed < 1")
    with pytest.raises(atsim.ParameterError, match="budget = 0"):
        atsim.falsify(requirement="AT1", budget=0)


def test_a_verdict_on_an_empty_window_raises_as_atsim_check_refuses_it(cli, tmp_path):
    # A formula that looks past the end: its robustness is infinite and `holds` was True for
    # `always` (and False for `eventually`) on no sample at all; atsim check refuses it.
    trace = {"time_s": [0.0, 1.0, 2.0], "speed_mph": [0.0, 1.0, 1.0]}
    path = tmp_path / "t.csv"
    path.write_text("time_s,speed_mph\n0,0\n1,1\n2,1\n")
    for spec in ["always[40,50] (speed_mph > 0)", "eventually[40,50] (speed_mph > 0)"]:
        with pytest.raises(atsim.RequirementError) as e:
            atsim.check(trace, spec=spec)
        p = cli("check", "--trace", path, "--spec", spec, ok=False)
        assert p.returncode == 1
        assert p.stderr.strip() == "error: --" + str(e.value), (p.stderr, str(e.value))
    run = atsim.simulate("sldemo", duration=5)
    with pytest.raises(atsim.RequirementError, match=r"^spec 'eventually\[40,50\] rpm > 0': the formula looks 50 s ahead but the run lasts 5 s, .*or lengthen the run \(duration=\)$"):
        atsim.check(run, spec="eventually[40,50] (rpm > 0)")
    with pytest.raises(atsim.RequirementError, match=r"^spec 'eventually\[40,50\] rpm > 0': the formula looks 50 s ahead but every falsification input lasts 30 s"):
        atsim.falsify(spec="eventually[40,50] (rpm > 0)", budget=3)
    # A window that reaches past the end but holds samples is judged on them, as by the CLI.
    assert atsim.check(trace, spec="always[0,50] (speed_mph < 2)")[0]["holds"]
