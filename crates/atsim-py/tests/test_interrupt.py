"""Ctrl-C stops long Rust work: a single run, a batch, a falsification, a fleet chunk.

`_thread.interrupt_main` delivers what Ctrl-C delivers (SIGINT's KeyboardInterrupt on the main
thread); each call would take many seconds without it.
"""

import _thread
import threading
import time

import numpy as np
import pytest

import atsim

# When the interrupt comes, s, and how soon after it the call must have stopped, s (each call
# runs for over a second without the interrupt, so a call that ignored it would fail).
AFTER_S = 0.3
WITHIN_S = 0.5


def _long_cycle():
    """A day of stop and go (the longest cycle a run takes, 24 h): 20 s launches and stops
    every 40 s with a jittered speed, 1 s points; over a second to run on a fast machine."""
    t = np.arange(0.0, 86400.0 + 1.0)
    p = t % 40.0
    v = np.where(p < 10.0, 1.5 * p, np.where(p < 20.0, 15.0 - 1.5 * (p - 10.0), 0.0))
    jitter = np.random.default_rng(1).uniform(-0.7, 0.7, len(t))
    return t, np.maximum(v + np.where(v > 1.0, jitter, 0.0), 0.0)


def _interrupted(call):
    """Runs `call` with an interrupt after AFTER_S; returns how long it took after it."""
    timer = threading.Timer(AFTER_S, _thread.interrupt_main)
    start = time.perf_counter()
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            call()
    finally:
        timer.cancel()
    return time.perf_counter() - start - AFTER_S


def test_an_interrupt_stops_a_single_run():
    cycle = _long_cycle()
    late = _interrupted(lambda: atsim.simulate("compact", cycle=cycle, sample_period=20.0))
    assert late < WITHIN_S, late
    # The package is usable at once, and a run without an interrupt is unchanged.
    r = atsim.simulate("seed")
    assert r.summary["shift_count"] > 0


def test_an_interrupt_stops_a_batch_on_threads():
    cycle = _long_cycle()
    jobs = [{"cycle": cycle, "sample_period": 20.0}] * 4
    late = _interrupted(lambda: atsim.simulate_many(({"vehicle": "compact", **j} for j in jobs), threads=2))
    assert late < WITHIN_S, late


def test_an_interrupt_stops_a_falsification():
    # Never falsified, a budget of hours: the search runs until the interrupt.
    spec = "always[0,30] speed_mph < 1000"
    late = _interrupted(lambda: atsim.falsify(spec=spec, budget=10**7, jobs=2))
    assert late < WITHIN_S, late
    late = _interrupted(lambda: atsim.falsify(spec=spec, budget=10**7, trials=50, jobs=2))
    assert late < WITHIN_S, late


def test_an_interrupt_stops_a_fleet_chunk():
    from conftest import ROOT

    train = ROOT / "data" / "vehicles" / "epa_2022_test_car_list_conventional_AT_train.csv"
    # Every training car in one chunk: about a minute of work on two threads.
    late = _interrupted(
        lambda: atsim.fleet(train, model="dynamic", threads=2, chunk_size=10**6, progress=False)
    )
    assert late < WITHIN_S, late


def test_runs_on_other_threads_are_unchanged():
    # Off the main thread no signal arrives: the runs neither look for one nor wait for the GIL.
    from concurrent.futures import ThreadPoolExecutor

    here = atsim.simulate("seed")
    with ThreadPoolExecutor(2) as ex:
        there = list(ex.map(lambda _: atsim.simulate("seed"), range(2)))
        many = ex.submit(atsim.simulate_many, [{"vehicle": "seed"}] * 2).result()
    for r in [*there, *many]:
        assert r.summary["shift_count"] == here.summary["shift_count"]
        np.testing.assert_array_equal(r.signals["vehicle_speed_mps"], here.signals["vehicle_speed_mps"])
