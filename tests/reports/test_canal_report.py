"""The canal report's Table II and its pairing of runs successful with both methods, on hand-made rows."""

import math

from biased_mppi.paper.reports.canal import ablation_table, choose_seed, paired_rows, predictor_table, table_two
from biased_mppi.paper.reports.stats import shown_k
from biased_mppi.paper.scenarios.canal import ABLATION


def _row(method, k, seed, outcome, time=math.nan, distance=math.nan, violation=False, wall=False):
    return {"method": method, "K": k, "seed": seed, "success": outcome == "success",
            "arrived_count": 4 if outcome == "success" else 1,
            "deadlock": outcome == "deadlock", "collision": outcome == "collision", "wall_collision": wall,
            "rule_violation": violation, "time_to_arrival": time, "distance_travelled": distance}


ROWS = [
    _row("biased", 50, 0, "success", 90.0, 60.0), _row("ia-mppi", 50, 0, "success", 100.0, 70.0, violation=True),
    _row("biased", 50, 1, "success", 95.0, 65.0), _row("ia-mppi", 50, 1, "collision", wall=True),
    _row("biased", 50, 2, "deadlock"), _row("ia-mppi", 50, 2, "deadlock", violation=True),
]


def test_paired_rows_keep_only_seeds_successful_with_both():
    paired = paired_rows(ROWS)
    assert {(r["method"], r["seed"]) for r in paired} == {("biased", 0), ("ia-mppi", 0)}


def test_table_two_counts_and_the_papers_numbers():
    text = table_two(ROWS)
    lines = {line.split(" | ")[1]: line for line in text.splitlines() if line.startswith("| 50 |")}
    # successes, (paper), deadlocks, (paper), collisions, (paper), of which wall, violations, (paper)
    assert lines["IA-MPPI"] == "| 50 | IA-MPPI | 1/3 | 34/50 | 1/3 | 0/50 | 1/3 | 16/50 | 1 | 2/3 | 22/50 | 6/12 |"
    assert lines["Biased-IA-MPPI"] == "| 50 | Biased-IA-MPPI | 2/3 | 40/50 | 1/3 | 10/50 | 0/3 | 0/50 | 0 | 0/3 | 18/50 | 9/12 |"
    assert "| 50 | 1 | 60.0 [60.0, 60.0] | 70.0 [70.0, 70.0] | 90.0 [90.0, 90.0] | 100.0 [100.0, 100.0] |" in text
    assert "Fisher" in text


def test_predictor_table_reports_the_shipped_models_validation_errors():
    text = predictor_table()
    for data in ("tracker", "planner"):
        for label in ("learned, own route known", "learned, route unknown", "constant velocity"):
            assert f"| {data} | {label} |" in text


def test_ablation_table_compares_with_and_without_the_learned_ancillary_on_common_seeds():
    rows = [dict(r, own_shares={"learned": 0.02, "gaussian": 0.98}) for r in ROWS if r["method"] == "biased"]
    rows += [_row(ABLATION, 50, 0, "success", 80.0, 61.0), _row(ABLATION, 50, 1, "deadlock"),
             _row(ABLATION, 50, 2, "deadlock"), _row(ABLATION, 50, 3, "success", 70.0, 60.0),  # seed 3: no pair
             _row(ABLATION, 200, 0, "success", 70.0, 60.0)]  # K = 200: no rows with the learned ancillary
    text = ablation_table(rows)
    lines = [line for line in text.splitlines() if line.startswith("| 50 |")]
    assert lines == ["| 50 | 3 | with the learned ancillary | 2.00 | 2/3 | 1/3 | 0/3 | 0/3 | 90.0 [90.0, 90.0] | "
                     "60.0 [60.0, 60.0] |",
                     "| 50 | 3 | without | - | 1/3 | 2/3 | 0/3 | 0/3 | 80.0 [80.0, 80.0] | 61.0 [61.0, 61.0] |"]
    assert "| 200 |" not in text and "Mann-Whitney" in text and "success p = 1" in text
    assert ablation_table([r for r in rows if r["method"] != ABLATION]) == ""


def test_an_unfinished_campaign_shows_both_methods_at_a_k_both_ran():
    # Biased-IA-MPPI has reached K = 500, IA-MPPI only K = 200 (seed 1 fails there, seed 0 does not)
    rows = ([_row("biased", 200, s, "success") for s in (0, 1)]
            + [_row("ia-mppi", 200, 0, "success"), _row("ia-mppi", 200, 1, "deadlock")]
            + [_row("biased", 500, s, "success") for s in (0, 1)])
    assert shown_k(rows, ("ia-mppi", "biased")) == 200
    assert choose_seed(rows, 200) == 1
    rows += [_row("ia-mppi", 500, 0, "collision")]  # one IA-MPPI run at 500 is enough
    assert shown_k(rows, ("ia-mppi", "biased")) == 500 and choose_seed(rows, 500) == 0
    assert shown_k(rows, ("biased",)) == 500 and shown_k(rows[:2], ("ia-mppi", "biased")) == 200
