"""The speed benchmark's tick figures: every case timed, each beside its own floor."""

from __future__ import annotations

import numpy as np

from vfsensor.benchmark import tick_figures


def test_every_tick_is_timed_beside_its_floor_and_the_host_baseline_beside_the_residual_ticks() -> None:
    fig = tick_figures(ticks=1000)
    for name in ("no_contact", "contact", "hands", "two_contacts", "residual", "calibrated", "calibrated_contact"):
        median, p99, ratio = fig[f"tick_{name}_us"], fig[f"tick_{name}_p99_us"], fig[f"tick_{name}_ratio"]
        assert 0 < median <= p99 and np.isfinite(p99), name
        assert ratio > 1.0, name  # a tick does at least the floor's Pinocchio calls
    assert fig["tick_residual_max_us"] >= fig["tick_residual_p99_us"]
    # a calibration's ticks cost their twins' and its friction and thresholds: not another kind
    assert 0.8 < fig["calibrated_cost"] < 3.0 and 0.8 < fig["calibrated_contact_cost"] < 3.0
    # a contact located from the residual searches on every tick: several times a carried one
    # (each against its own floor: the host's speed drifts between the cases)
    assert fig["tick_residual_ratio"] > 2 * fig["tick_contact_ratio"]
    # the fixed computation is sized on the residual-located ticks of the same run
    assert 0.3 < fig["host_median_us"] / fig["tick_residual_us"] < 3.0
    assert fig["host_max_us"] >= fig["host_median_us"]


def test_a_run_of_one_block_still_has_its_host_baseline() -> None:
    fig = tick_figures(ticks=40)
    assert 0 < fig["host_median_us"] <= fig["host_max_us"]


def test_the_host_pause_bench_measures_its_two_figures() -> None:
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
    import host

    fig = host.main(["--seconds", "0.8"])
    assert all(fig[f"pauses_over_{t:g}_ms_per_min"] >= 0 for t in host.THRESHOLDS_MS)
    assert fig["pauses_over_0.1_ms_per_min"] >= fig["pauses_over_1_ms_per_min"]
    for length in (100, 300):  # each computation sized to its length, its maximum at least its median
        median = fig[f"fixed_{length}us_median_us"]
        assert 0.3 < median / length < 3.0
        assert median <= fig[f"fixed_{length}us_p99_us"] <= fig[f"fixed_{length}us_max_us"]
