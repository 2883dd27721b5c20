"""atsim.fleet: the CLI's fleet.csv row for row (threads), Dask and Ray equal threads, bad rows
and lost chunks land in skipped, bad input raises."""

import csv
import io
import json
import math
import warnings

import pandas as pd
import pytest

import atsim
from atsim import _fleet

from conftest import ROOT

TRAIN = ROOT / "data" / "vehicles" / "epa_2022_test_car_list_conventional_AT_train.csv"
ETW = "Equivalent Test Weight (lbs.)"
TEXT_COLUMNS = ("test_vehicle_id", "configuration", "make", "model", "family", "vehicle_type",
                "measured_note")
KEY = ("Test Vehicle ID", "Test Veh Configuration #")


def subset(tmp_path, n_cars, bad=False):
    """The rows of the training file's first `n_cars` cars (and, with `bad`, a copy of the first
    car's FTP row with a zero test weight), written to a CSV."""
    with open(TRAIN, encoding="utf-8-sig", newline="") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], rows[1:]
    key = [header.index(k) for k in KEY]
    keys = list(dict.fromkeys(tuple(r[i] for i in key) for r in body))[:n_cars]
    kept = [r for r in body if tuple(r[i] for i in key) in keys]
    if bad:
        b = list(kept[0])
        b[key[0]] = "BADCAR"
        b[header.index(ETW)] = "0"
        kept.append(b)
    out = io.StringIO()
    csv.writer(out, lineterminator="\n").writerows([header, *kept])
    p = tmp_path / f"list{n_cars}{'bad' if bad else ''}.csv"
    p.write_text(out.getvalue(), encoding="utf-8")
    return p


def cli_fleet(cli, path, model, tmp_path):
    out = tmp_path / f"out-{model}"
    cli("fleet", path, "--out", out, "--model", model, "--jobs", "2")
    table = pd.read_csv(out / "fleet.csv", dtype=str, keep_default_na=False)
    skipped = pd.read_csv(out / "skipped.csv", dtype=str, keep_default_na=False)
    summary = json.loads((out / "summary.json").read_text())
    return table, skipped, summary


def assert_equals_cli(cars, table):
    assert list(cars.columns) == list(table.columns) == list(_fleet.FLEET_COLUMNS)
    assert len(cars) == len(table) > 0
    for (_, py), (_, rs) in zip(cars.iterrows(), table.iterrows()):
        for col in cars.columns:
            v, s = py[col], rs[col]
            if col in TEXT_COLUMNS:
                assert v == s, (col, v, s)
            elif col in ("displacement_l", "rated_hp", "gears", "etw_lb"):
                assert float(v) == float(s), (col, v, s)
            elif isinstance(v, float) and math.isnan(v):
                assert s == "", (col, v, s)
            else:
                assert f"{v:.3f}" == s, (col, v, s)


def assert_same_figures(a, b):
    for k in ("cars_in_file", "cars_modelled", "cars_skipped", "model", "city", "highway",
              "bag1_over_bag3", "bag2_over_bag3", "worst", "by_gears", "by_vehicle_type",
              "cars_outside_band"):
        assert a[k] == b[k], k


@pytest.fixture(scope="module")
def quasi(tmp_path_factory):
    path = subset(tmp_path_factory.mktemp("fleet"), 6, bad=True)
    return path, atsim.fleet(path, model="quasi-static", progress=False)


def test_threads_equal_the_cli_row_for_row(cli, quasi, tmp_path):
    path, (cars, skipped, summary) = quasi
    table, cli_skipped, cli_summary = cli_fleet(cli, path, "quasi-static", tmp_path)
    assert len(cars) == 6
    assert_equals_cli(cars, table)
    assert list(skipped.columns) == list(cli_skipped.columns) == list(_fleet.SKIPPED_COLUMNS)
    assert skipped.to_dict("records") == cli_skipped.to_dict("records")
    # The summary has summary.json's keys (but outputs: nothing is written) and its figures.
    assert set(summary) == set(cli_summary) - {"outputs"}
    assert summary["file"] == str(path) and summary["jobs"] >= 1 and summary["wall_s"] > 0
    # The same numbers: summary.json's floats are printed round-trip exact.
    assert_same_figures(summary, cli_summary)


def test_a_malformed_row_is_skipped_with_its_reason(quasi):
    _, (cars, skipped, summary) = quasi
    assert list(skipped["test_vehicle_id"]) == ["BADCAR"]
    reason = skipped["reason"][0]
    assert ETW in reason and "0" in reason, reason
    assert "BADCAR" not in set(cars["test_vehicle_id"])
    assert (summary["cars_in_file"], summary["cars_modelled"], summary["cars_skipped"]) == (7, 6, 1)


def test_dynamic_equals_the_cli(cli, tmp_path):
    path = subset(tmp_path, 1)
    cars, skipped, summary = atsim.fleet(path, progress=False)
    table, _, cli_summary = cli_fleet(cli, path, "dynamic", tmp_path)
    assert_equals_cli(cars, table)
    assert skipped.empty and summary["model"] == cli_summary["model"] == "dynamic"


def test_chunking_does_not_change_rows(quasi):
    path, (cars, skipped, summary) = quasi
    c, s, f = atsim.fleet(path, model="quasi-static", threads=1, chunk_size=1, progress=False)
    pd.testing.assert_frame_equal(c, cars)
    pd.testing.assert_frame_equal(s, skipped)
    assert_same_figures(f, summary)
    assert f["jobs"] == 1


def test_dask_equals_threads(quasi):
    distributed = pytest.importorskip("distributed")
    path, (cars, skipped, summary) = quasi
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        with distributed.Client(cluster) as client:
            c, s, f = atsim.fleet(path, model="quasi-static", backend="dask", client=client, progress=False)
    pd.testing.assert_frame_equal(c, cars)
    pd.testing.assert_frame_equal(s, skipped)
    assert_same_figures(f, summary)
    assert f["jobs"] == 2


def test_ray_equals_threads(quasi):
    ray = pytest.importorskip("ray")
    path, (cars, skipped, summary) = quasi
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        c, s, f = atsim.fleet(path, model="quasi-static", backend="ray", progress=False)
    finally:
        ray.shutdown()
    pd.testing.assert_frame_equal(c, cars)
    pd.testing.assert_frame_equal(s, skipped)
    assert_same_figures(f, summary)


def test_a_lost_chunk_lands_in_skipped(monkeypatch, quasi):
    path, (cars, _, _) = quasi
    real = _fleet._run_chunk

    def flaky(text, indices, model, threads):
        if indices == [2]:
            raise RuntimeError("worker lost")
        return real(text, indices, model, threads)

    monkeypatch.setattr(_fleet, "_run_chunk", flaky)
    c, s, f = atsim.fleet(path, model="quasi-static", chunk_size=1, progress=False)
    pd.testing.assert_frame_equal(c.reset_index(drop=True), cars.drop(index=2).reset_index(drop=True))
    lost = s[s["test_vehicle_id"] == cars["test_vehicle_id"][2]]
    assert list(lost["reason"]) == ["simulation failed: RuntimeError: worker lost"]
    assert (f["cars_in_file"], f["cars_modelled"], f["cars_skipped"]) == (7, 5, 2)


def test_bad_input_raises(tmp_path):
    with pytest.raises(atsim.ParameterError, match="cannot read Test Car List '.*nope.csv': No such file"):
        atsim.fleet(tmp_path / "nope.csv")
    other = tmp_path / "other.csv"
    other.write_text("a,b\n1,2\n")
    with pytest.raises(atsim.ParameterError, match="other.csv: .*Test Vehicle ID"):
        atsim.fleet(other)
    good = subset(tmp_path, 1)
    with pytest.raises(atsim.ParameterError, match="model = 'fast': must be dynamic or quasi-static"):
        atsim.fleet(good, model="fast")
    with pytest.raises(atsim.ParameterError, match="threads = 0: must be a whole number at least 1 and at most 1024"):
        atsim.fleet(good, threads=0)
    with pytest.raises(atsim.ParameterError, match="chunk_size = 0: must be at least 1"):
        atsim.fleet(good, chunk_size=0)
    with pytest.raises(atsim.SweepError, match="backend = 'spark'"):
        atsim.fleet(good, backend="spark")


def test_help_is_useful():
    doc = atsim.fleet.__doc__
    for word in ("quasi-static", "dask", "ray", "fleet.csv", "skipped", "summary.json"):
        assert word in doc, word


def test_a_car_that_leaves_epas_speed_band_is_flagged_as_the_cli_flags_it(cli, tmp_path):
    # The first car and a 40 hp copy of it, which cannot keep up with the cycles.
    with open(TRAIN, encoding="utf-8-sig", newline="") as f:
        rows = list(csv.reader(f))
    header, first = rows[0], rows[1:3]
    slow = [list(r) for r in first]
    for r in slow:
        r[header.index("Test Vehicle ID")] = "SLOWCAR"
        r[header.index("Rated Horsepower")] = "40"
    path = tmp_path / "slow.csv"
    with open(path, "w", newline="") as f:
        csv.writer(f, lineterminator="\n").writerows([header, *first, *slow])
    # Warned as the CLI warns on stderr (the columns alone went unnoticed in a notebook).
    with pytest.warns(UserWarning, match=r"^1 of 2 cars cannot drive the cycles: .*SLOWCAR") as w:
        cars, _, summary = atsim.fleet(path, model="quasi-static", progress=False)
    assert len(w) == 1 and "summary['cars_outside_band']" in str(w[0].message), str(w[0].message)
    assert w[0].filename == __file__
    band = dict(zip(cars["test_vehicle_id"], cars["time_outside_band_s"]))
    assert band["SLOWCAR"] > 10.0 and band[first[0][header.index("Test Vehicle ID")]] == 0.0
    assert [c["test_vehicle_id"] for c in summary["cars_outside_band"]] == ["SLOWCAR"]
    table, _, cli_summary = cli_fleet(cli, path, "quasi-static", tmp_path)
    assert_equals_cli(cars, table)
    assert summary["cars_outside_band"] == cli_summary["cars_outside_band"]
    # A fleet that keeps to the band: no warning.
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        atsim.fleet(subset(tmp_path, 1), model="quasi-static", progress=False)
