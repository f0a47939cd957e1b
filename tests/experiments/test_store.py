"""The results file's encoding: strict JSON lines, non-finite floats tagged, read back as the same values."""

import json
import math

import pytest

from biased_mppi.experiments import ResultsError, ResultsStore
from biased_mppi.experiments.store import FORMAT, FORMAT_VERSION, dumps_line, loads_line

NAN, INF = float("nan"), float("inf")


def same(a, b) -> bool:
    """Exact equality of JSON-like values, where NaN equals NaN (and not None or a string)."""
    if isinstance(a, float) and isinstance(b, float):
        return (math.isnan(a) and math.isnan(b)) or a == b
    if isinstance(a, dict) and isinstance(b, dict):
        return list(a) == list(b) and all(same(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    return type(a) is type(b) and a == b


def strict_loads(line: str):
    """RFC 8259 JSON: Python's parser with its NaN / Infinity extension refused."""
    def refuse(token):
        raise ValueError(f"{token} is not JSON")

    return json.loads(line, parse_constant=refuse)


ROWS = [
    {"scenario": "toy", "method": "biased", "K": 16, "seed": 0, "total_cost": INF, "min_clearance": -INF,
     "final_angle": NAN, "ok": True, "label": "nan", "other": "inf", "zero": 0.0, "count": 3,
     "per_step": [1.5, NAN, INF, -INF, None],
     "config": {"plan_filter": None, "bounds": {"lower": -INF, "upper": INF}, "eta": [2.0, NAN],
                "nested": [{"x": NAN}, [INF, [-INF]]]},
     "version": "0.1.0"},
    {"scenario": "toy", "method": "switching", "K": None, "seed": 0, "total_cost": 12.5, "final_angle": NAN,
     "config": {"plan_filter": None}, "version": "0.1.0"},
]


def test_non_finite_floats_and_none_round_trip_exactly(tmp_path):
    path = tmp_path / "r.jsonl"
    store = ResultsStore(path, "toy", meta={"options": {"margin": INF, "note": None}})
    store.extend(ROWS)
    reopened = ResultsStore(path, "toy")
    assert same(reopened.rows, ROWS)
    row = reopened.rows[0]
    assert math.isnan(row["final_angle"]) and row["total_cost"] == INF and row["min_clearance"] == -INF
    assert row["per_step"][-1] is None and row["config"]["plan_filter"] is None  # None stays None, not NaN
    assert row["label"] == "nan" and row["other"] == "inf"  # strings stay strings
    assert reopened.rows[1]["K"] is None and math.isnan(reopened.rows[1]["final_angle"])
    assert same(reopened.header["options"], {"margin": INF, "note": None})
    assert reopened.done(("toy", "switching", None, 0))


def test_every_line_is_strict_json(tmp_path):
    path = tmp_path / "r.jsonl"
    ResultsStore(path, "toy", meta={"options": {"margin": -INF}}).extend(ROWS)
    lines = path.read_text().splitlines()
    assert len(lines) == 1 + len(ROWS)
    parsed = [strict_loads(line) for line in lines]
    assert parsed[0]["format"] == FORMAT and parsed[0]["options"] == {"margin": {"$float": "-inf"}}
    assert parsed[1]["final_angle"] == {"$float": "nan"} and parsed[1]["total_cost"] == {"$float": "inf"}
    assert parsed[1]["config"]["plan_filter"] is None and parsed[2]["K"] is None
    assert "NaN" not in path.read_text() and "Infinity" not in path.read_text()


def test_dumps_and_loads_line_are_inverse_and_tuples_become_lists():
    value = {"a": (1.0, NAN), "b": [{"c": -INF}], "d": None}
    line = dumps_line(value)
    assert same(loads_line(line), {"a": [1.0, NAN], "b": [{"c": -INF}], "d": None})
    assert same(strict_loads(line), {"a": [1.0, {"$float": "nan"}], "b": [{"c": {"$float": "-inf"}}], "d": None})


def test_old_lines_with_bare_nan_and_infinity_still_load(tmp_path):
    """Files written before the encoding (json.dumps(allow_nan=True)) keep their meaning."""
    path = tmp_path / "r.jsonl"
    header = {"format": FORMAT, "format_version": FORMAT_VERSION, "experiment": "toy"}
    old = {"scenario": "toy", "method": "classic", "K": None, "seed": 1, "total_cost": INF, "final_angle": NAN,
           "min_clearance": -INF, "config": {"plan_filter": None, "eta": [NAN, 1.0]}}
    text = json.dumps(header) + "\n" + json.dumps(old, allow_nan=True) + "\n"
    assert "NaN" in text and "-Infinity" in text
    path.write_text(text)
    store = ResultsStore(path, "toy")
    assert same(store.rows, [old])
    store.append({**ROWS[1], "seed": 2})  # a new row after old ones: mixed files read back too
    assert same(ResultsStore(path, "toy").rows, [old, {**ROWS[1], "seed": 2}])


def test_reserved_key_is_refused_and_a_malformed_tag_is_corruption(tmp_path):
    path = tmp_path / "r.jsonl"
    store = ResultsStore(path, "toy")
    before = path.read_text()
    with pytest.raises(ResultsError, match="reserved key"):
        store.append({"scenario": "toy", "method": "m", "K": 1, "seed": 0, "config": {"$float": "nan"}})
    assert path.read_text() == before and not store.rows  # nothing written
    with open(path, "a") as f:
        f.write('{"scenario": "toy", "method": "m", "K": 1, "seed": 0, "x": {"$float": "big"}}\n')
    with pytest.raises(ResultsError, match="line 2 is corrupt"):
        ResultsStore(path, "toy")


def test_a_read_only_store_creates_nothing_cuts_nothing_and_refuses_appends(tmp_path):
    path = tmp_path / "sub" / "results.jsonl"
    store = ResultsStore(path, "toy", meta={"options": {"a": 1}}, read_only=True)
    assert store.rows == [] and store.header["options"] == {"a": 1} and not path.parent.exists()
    with pytest.raises(ResultsError, match="read-only"):
        store.append(ROWS[1])
    ResultsStore(path, "toy").append(ROWS[1])
    torn = path.read_bytes() + b'{"scenario": "toy", "meth'
    path.write_bytes(torn)
    store = ResultsStore(path, "toy", read_only=True)
    assert len(store.rows) == 1 and store.torn_tail and path.read_bytes() == torn  # reported, not cut
    assert ResultsStore(path, "toy").torn_tail and path.read_bytes() != torn  # a writer cuts it


# ---------------------------------------------------------------------- renamed methods
ALIASES = {"classic": "mppi"}  # {legacy name: method}, as a scenario's legacy_methods


def _legacy_file(path, seeds=(0, 1)):
    header = {"format": FORMAT, "format_version": FORMAT_VERSION, "experiment": "toy"}
    rows = [{"scenario": "toy", "method": m, "K": 16, "seed": s} for m in ("biased", "classic") for s in seeds]
    path.write_text("".join(dumps_line(v) + "\n" for v in [header, *rows]))
    return path.read_bytes()


def test_legacy_method_names_are_read_under_the_new_name_and_count_as_done(tmp_path):
    path = tmp_path / "r.jsonl"
    before = _legacy_file(path)
    store = ResultsStore(path, "toy", read_only=True, aliases=ALIASES)
    assert [(r["method"], r["seed"]) for r in store.rows] == [("biased", 0), ("biased", 1), ("mppi", 0), ("mppi", 1)]
    assert store.done(("toy", "mppi", 16, 1)) and not store.done(("toy", "classic", 16, 1))
    assert store.spellings == {"mppi": "classic"}
    assert path.read_bytes() == before  # the file is never rewritten
    assert ResultsStore(path, "toy", read_only=True).rows[2]["method"] == "classic"  # without aliases: as written


def test_a_folder_that_spells_a_method_the_legacy_way_keeps_that_spelling(tmp_path):
    path = tmp_path / "r.jsonl"
    _legacy_file(path, seeds=(0,))
    with ResultsStore(path, "toy", aliases=ALIASES) as store:
        store.append({"scenario": "toy", "method": "mppi", "K": 16, "seed": 1})
        with pytest.raises(ResultsError, match="already in"):  # the legacy row is that run: no duplicate
            store.append({"scenario": "toy", "method": "mppi", "K": 16, "seed": 0})
        assert store.rows[-1]["method"] == "mppi"
    written = [loads_line(line)["method"] for line in path.read_text().splitlines()[1:]]
    assert written == ["biased", "classic", "classic"]  # one name per method in one file
    assert [r["method"] for r in ResultsStore(path, "toy", aliases=ALIASES).rows] == ["biased", "mppi", "mppi"]


def test_a_new_folder_gets_the_new_names(tmp_path):
    path = tmp_path / "r.jsonl"
    with ResultsStore(path, "toy", aliases=ALIASES) as store:
        store.append({"scenario": "toy", "method": "mppi", "K": 16, "seed": 0})
        store.append({"scenario": "toy", "method": "classic", "K": 16, "seed": 1})  # a legacy name given: renamed
        assert store.spellings == {} and [r["method"] for r in store.rows] == ["mppi", "mppi"]
    assert [loads_line(line)["method"] for line in path.read_text().splitlines()[1:]] == ["mppi", "mppi"]
