"""The soak benchmark's bookkeeping, on a short shift (the 1000-trial figures are in docs)."""

from __future__ import annotations

import pytest


@pytest.mark.sim
def test_a_short_soak_repeats_its_first_trial_last_and_reads_memory(ram_cell):
    from skills.apps.bench import bench_soak

    seen = []
    figures = bench_soak(ram_cell, trials=3, progress=lambda *a: seen.append(a))
    assert figures["trials"] == 3 and len(seen) == 3
    assert figures["first_equals_last"] is True  # seed 0 at the start and at the end
    assert figures["first"] == figures["last"]
    assert figures["success"] == 3  # seeds 0, 1, 0 all seat on the RAM cell
    assert figures["rss_mb"] > 100
    assert figures["rss_growth_mb"] is None  # 3 trials cannot show a growth
    assert figures["rss_slope_mb_per_1000"] is None
