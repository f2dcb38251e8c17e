"""``progress.json``'s ranges and totals as units land in any order, kept as they land (a fleet's client
saves one per unit: the thousandth costs what the first did)."""

from __future__ import annotations

import json
import random

import job.manifest as manifest_module
from job.manifest import JobManifest, UnitDone


def _unit(n: int) -> UnitDone:
    status = {"ok": 60 + n % 5, "decode_error": n % 3} if n % 3 else {"ok": 64}
    return UnitDone(
        n,
        "a.bag",
        "/cam",
        64 * n,
        64 * n + 64,
        sum(status.values()),
        status,
        n % 2,
        5 * sum(status.values()),
        (n, n + 1),
        1000,
        2000,
    )


def _from_scratch(units: list[UnitDone]) -> dict:
    numbers = sorted(u.number for u in units)
    ranges: list[list[int]] = []
    for n in numbers:
        if ranges and ranges[-1][1] == n:
            ranges[-1][1] = n + 1
        else:
            ranges.append([n, n + 1])
    counts: dict[str, int] = {}
    for u in units:
        for k, v in u.status_counts.items():
            counts[k] = counts.get(k, 0) + v
    return {
        "done": ranges,
        "totals": {
            "rows": sum(u.rows for u in units),
            "messages": sum(u.messages for u in units),
            "cluster_capped": sum(u.cluster_capped for u in units),
            "status_counts": counts,
        },
    }


def test_ranges_and_totals_as_units_land_out_of_order_and_twice(tmp_path):
    rng = random.Random(7)
    order = list(range(40))
    rng.shuffle(order)
    manifest = JobManifest({"f": 1}, 40)
    manifest.begin_session()
    landed = []
    for i, n in enumerate(order):
        manifest.unit_landed(_unit(n))
        landed.append(_unit(n))
        if i % 7 == 3:  # a lost result computed again lands twice: counted once
            manifest.unit_landed(_unit(n))
        saved = json.loads(manifest.save(tmp_path).read_text())
        expected = _from_scratch(landed)
        assert saved["done"] == expected["done"]
        assert saved["totals"]["rows"] == expected["totals"]["rows"]
        assert saved["totals"]["messages"] == expected["totals"]["messages"]
        assert saved["totals"]["cluster_capped"] == expected["totals"]["cluster_capped"]
        assert saved["totals"]["status_counts"] == expected["totals"]["status_counts"]
    assert saved["done"] == [[0, 40]]
    again = JobManifest.load(tmp_path)
    assert again.listed == list(range(40)) and again.totals == saved["totals"]


def test_a_save_tallies_only_the_units_landed_since_the_last(tmp_path, monkeypatch):
    tallied = []
    add = manifest_module._add_to_ranges
    counted = lambda ranges, n: (tallied.append(n), add(ranges, n))  # noqa: E731
    monkeypatch.setattr(manifest_module, "_add_to_ranges", counted)
    manifest = JobManifest({"f": 1}, 3000)
    manifest.begin_session()
    for n in range(3000):
        manifest.unit_landed(_unit(n))
        manifest.to_json()
        manifest.current_totals()
    assert tallied == list(range(3000))  # each unit once: from scratch, 4.5 million
    assert manifest.to_json()["done"] == [[0, 3000]]
