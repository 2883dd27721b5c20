"""Sweeps on threads, on a 2-worker Dask LocalCluster (processes) and on local Ray agree row for
row; failures are rows; bad input raises."""

import pandas as pd
import pytest

import atsim

VARIANTS = [
    {},
    {"vehicle.mass_kg": 1450.0},
    {"vehicle.mass_kg": 1100.0, "gearbox.final_drive_ratio": 4.1},
    {"vehicle.mass_kg": -5.0},  # a failed variant: its rows carry the error
]
CASES = [
    {"cycle": "udds", "duration": 60},
    {"maneuver": "passing", "duration": 10},
    {"scenario": {"duration_s": 5, "throttle_pct": {"points": [[0, 100]]}}, "name": "wot"},
]


def assert_same_rows(a, b):
    assert list(a.columns) == list(b.columns)
    pd.testing.assert_frame_equal(a.reset_index(drop=True), b.reset_index(drop=True))


@pytest.fixture(scope="module")
def threads_sweep():
    return atsim.sweep("compact", VARIANTS, CASES, progress=False)


def test_threads_sweep_rows(threads_sweep):
    df = threads_sweep
    assert len(df) == len(VARIANTS) * len(CASES)
    assert list(df["case"][:3]) == ["udds", "passing", "wot"]
    assert df.columns[0] == "variant" and "vehicle.mass_kg" in df.columns
    for col in ("fuel.fuel_g", "shift_count", "energy.residual_rel", "duration_s", "trace.speed_rmse_kmh"):
        assert col in df.columns, col
    good = df[df["variant"] < 3]
    assert good["error"].isna().all()
    assert (good["fuel.fuel_g"] > 0).all()
    bad = df[df["variant"] == 3]
    assert len(bad) == 3
    assert bad["error"].str.contains("vehicle.mass_kg = -5: must be a finite number greater than 0").all()
    # Heavier car, more fuel on the same cycle.
    udds = good[good["case"] == "udds"].set_index("variant")["fuel.fuel_g"]
    assert udds[1] > udds[2]
    # A row equals the single run.
    one = atsim.simulate(atsim.Vehicle.preset("compact").with_params(VARIANTS[1]), cycle="udds", duration=60)
    row = df[(df["variant"] == 1) & (df["case"] == "udds")].iloc[0]
    assert row["fuel.fuel_g"] == one.summary["fuel"]["fuel_g"]
    assert row["shift_count"] == one.summary["shift_count"]


def test_count_columns_are_integers(threads_sweep):
    # Before: shift_count and final_gear came back as float64 (a run's `gear` is int64).
    counts = ("shift_count", "final_gear", "integrator_steps", "rejected_steps", "rhs_evaluations")
    ok = atsim.sweep("compact", VARIANTS[:2], CASES[1:], progress=False)
    for col in counts:
        assert ok[col].dtype == "int64", (col, ok[col].dtype)
    # With a failed row (no figures) pandas' nullable integers, the failed rows <NA>.
    for col in counts:
        assert str(threads_sweep[col].dtype) == "Int64", (col, threads_sweep[col].dtype)
        assert threads_sweep[col].isna().sum() == len(CASES), col
    assert (ok["final_gear"] >= 1).all()


def test_chunking_does_not_change_rows(threads_sweep):
    for size in (1, 5):
        assert_same_rows(atsim.sweep("compact", VARIANTS, CASES, chunk_size=size, threads=2, progress=False), threads_sweep)


def test_dataframe_variants(threads_sweep):
    frame = pd.DataFrame({"vehicle.mass_kg": [1450.0, 1100.0], "gearbox.final_drive_ratio": [None, 4.1]})
    frame = frame.astype(object).where(frame.notna(), None)
    rows = [{k: v for k, v in r.items() if v is not None} for r in frame.to_dict("records")]
    df = atsim.sweep("compact", rows, CASES[:1], progress=False)
    assert list(df["fuel.fuel_g"]) == list(threads_sweep[threads_sweep["case"] == "udds"]["fuel.fuel_g"][1:3])
    df2 = atsim.sweep("compact", pd.DataFrame({"vehicle.mass_kg": [1450.0, 1100.0]}), "udds", progress=False)
    assert len(df2) == 2 and df2["error"].isna().all()


def test_dask_sweep_equals_threads(threads_sweep):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        with distributed.Client(cluster) as client:
            df = atsim.sweep("compact", VARIANTS, CASES, backend="dask", client=client, progress=False)
            assert_same_rows(df, threads_sweep)
            # By address too.
            df = atsim.sweep("compact", VARIANTS, CASES, backend="dask", client=cluster.scheduler_address, progress=False)
            assert_same_rows(df, threads_sweep)
            # A campaign spread over the workers has the statistics of the local one.
            local = atsim.falsify(requirement="AT1", budget=30, trials=3, seed=5)
            spread = atsim.falsify(requirement="AT1", budget=30, trials=3, seed=5, backend="dask", client=client)
            for k in ("trials", "successes", "success_rate", "mean_simulations", "simulations_run"):
                assert spread[k] == local[k], k
            assert [t["robustness"] for t in spread["per_trial"]] == [t["robustness"] for t in local["per_trial"]]


def test_ray_sweep_equals_threads(threads_sweep):
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        df = atsim.sweep("compact", VARIANTS, CASES, backend="ray", progress=False)
        assert_same_rows(df, threads_sweep)
    finally:
        ray.shutdown()


def test_sweep_bad_input():
    with pytest.raises(atsim.SweepError, match="variants: empty"):
        atsim.sweep("compact", [], CASES)
    with pytest.raises(atsim.SweepError, match="cases: empty"):
        atsim.sweep("compact", [{}], [])
    with pytest.raises(atsim.SweepError, match=r"cases\[0\] = 'nope': not a manoeuvre"):
        atsim.sweep("compact", [{}], ["nope"])
    with pytest.raises(atsim.SweepError, match=r"cases\[0\]: unknown key 'cycles'"):
        atsim.sweep("compact", [{}], [{"cycles": "udds"}])
    with pytest.raises(atsim.SweepError, match="backend = 'spark'"):
        atsim.sweep("compact", [{}], ["udds"], backend="spark")
    # Two cases of one name made rows that nothing told apart.
    with pytest.raises(atsim.SweepError, match=r"cases\[1\]: name 'udds' is also cases\[0\]'s"):
        atsim.sweep("compact", [{}], ["udds", {"cycle": "udds", "duration": 100}])
    with pytest.raises(atsim.SweepError, match="not one dict"):
        atsim.sweep("compact", {"vehicle.mass_kg": 1}, ["udds"])
    df = atsim.sweep("compact", [{"vehicle.mass_kg": "x"}, {}], [{"maneuver": "passing", "duration": 2}], progress=False)
    assert "invalid type" in df["error"][0] and df["error"].isna()[1]


def test_dead_cluster_raises():
    pytest.importorskip("distributed")
    with pytest.raises(atsim.SweepError, match="cannot reach the Dask scheduler at tcp://127.0.0.1:9"):
        atsim.sweep("compact", [{}], ["udds"], backend="dask", client="tcp://127.0.0.1:9")
    distributed = pytest.importorskip("distributed")
    cluster = distributed.LocalCluster(n_workers=1, processes=False, dashboard_address=None)
    client = distributed.Client(cluster)
    client.close()
    cluster.close()
    with pytest.raises(atsim.SweepError, match="the Dask client is closed"):
        atsim.sweep("compact", [{}], ["udds"], backend="dask", client=client)


def test_a_lost_chunk_keeps_the_other_rows(monkeypatch, threads_sweep):
    from atsim import _sweep

    real = _sweep._run_chunk

    def flaky(base, pairs, cases, threads):
        if any(v.get("vehicle.mass_kg") == 1450.0 for v, _ in pairs):
            raise RuntimeError("worker lost")
        return real(base, pairs, cases, threads)

    monkeypatch.setattr(_sweep, "_run_chunk", flaky)
    df = atsim.sweep("compact", VARIANTS, CASES, chunk_size=1, progress=False)
    lost = df["variant"] == 1
    assert (df.loc[lost, "error"] == "RuntimeError: worker lost").all()
    kept = df[~lost].reset_index(drop=True)
    want = threads_sweep[threads_sweep["variant"] != 1].reset_index(drop=True)
    pd.testing.assert_frame_equal(kept, want)
