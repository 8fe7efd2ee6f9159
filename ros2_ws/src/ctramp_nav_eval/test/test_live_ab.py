"""The live A/B check's analysis on synthetic runs: coverage at a sim time from a series, the paired
summary, the sign count and the verdict, and the time to 80 % coverage (ctramp_nav_eval.live_ab)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from ctramp_nav_eval.live_ab import (WITH, WITHOUT, coverage_at, mapping_lag_s, markdown, needed_matches,
                                     read_time, seed_row, sign_matches, summarize, time_summary, time_to_coverage)
from ctramp_nav_eval.paired_stats import wilcoxon_p
from ctramp_nav_eval.report import median_ci


def test_coverage_at_takes_the_last_sample_at_or_before_the_time():
    series = [(10.0, 0.3), (0.5, 0.05), (5.0, 0.2), (150.2, 0.71), (149.7, 0.7)]   # arrival order, not time order
    assert coverage_at(series, 5.0) == 0.2            # a sample stamped exactly then
    assert coverage_at(series, 7.5) == 0.2            # between samples: the earlier one holds
    assert coverage_at(series, 150.0) == 0.7
    assert coverage_at(series, 150.2) == 0.71


def test_coverage_at_is_nan_where_the_series_says_nothing():
    series = [(1.0, 0.1), (20.0, 0.4)]
    assert math.isnan(coverage_at(series, 0.5))       # before the first map
    assert math.isnan(coverage_at(series, 20.5))      # the run was not observed that long
    assert math.isnan(coverage_at([], 1.0))


def _run(cov, rtf=1.0, mapped=2.0, error=None):
    return {"coverage": cov, "rtf": rtf, "wall_s": 170.0, "team_mapping_from_s": mapped, "error": error}


def test_seed_row_difference_is_with_minus_without_and_none_when_a_run_failed():
    row = seed_row(1_000_000, _run(0.75), _run(0.7))
    assert row["difference"] == pytest.approx(0.05) and row[WITH]["coverage"] == 0.75
    assert seed_row(1, _run(None, error="sim time stalled"), _run(0.7))["difference"] is None


def test_sign_matches_counts_only_the_expected_strict_sign():
    diffs = [0.1, 0.02, -0.03, 0.0, None, float("nan")]
    assert sign_matches(diffs, "+") == 2
    assert sign_matches(diffs, "-") == 1
    with pytest.raises(ValueError, match="expect_sign"):
        sign_matches(diffs, "up")


def test_needed_matches_is_seven_in_ten_rounded_up():
    assert [needed_matches(n) for n in (1, 3, 10, 11, 20, 30)] == [1, 3, 7, 8, 14, 21]


def _rows(diffs):
    rows = []
    for k, d in enumerate(diffs):
        seed = 1_000_000 + k
        if d is None:
            rows.append(seed_row(seed, _run(None, error="run_stack exited with code 1"), _run(0.6)))
        else:
            rows.append(seed_row(seed, _run(0.6 + d, mapped=8.0), _run(0.6, mapped=2.0)))
    return rows


def test_summary_eight_of_ten_agrees_and_uses_the_paired_statistics():
    diffs = [0.05, 0.03, 0.08, -0.02, 0.01, 0.04, 0.06, 0.02, 0.07, None]    # 8 up, 1 down, 1 failed
    s = summarize(_rows(diffs))
    ok = [d for d in diffs if d is not None]
    assert s["n_seeds"] == 10 and s["n_paired"] == 9 and s["failed_seeds"] == [1_000_009]
    assert s["sign_matches"] == 8 and s["needed"] == 7 and s["agrees"] is True
    med, lo, hi, _ = median_ci(ok)
    assert s["median_difference"] == pytest.approx(med) and s["ci95"] == pytest.approx([lo, hi])
    assert lo <= med <= hi
    assert s["wilcoxon_p"] == pytest.approx(wilcoxon_p(ok)) and s["wilcoxon_p"] < 0.05


def test_summary_six_of_ten_does_not_agree_and_a_negative_expectation_flips_it():
    diffs = [0.05, 0.03, 0.08, -0.02, 0.01, 0.04, -0.06, 0.02, -0.07, 0.0]    # 6 up, 3 down, 1 equal
    assert summarize(_rows(diffs))["agrees"] is False
    flipped = summarize(_rows([-d for d in diffs]), expect_sign="-")
    assert flipped["sign_matches"] == 6 and flipped["agrees"] is False
    assert summarize(_rows([-0.01] * 10), expect_sign="-")["agrees"] is True


def test_summary_with_every_seed_failed_has_no_numbers_and_does_not_agree():
    s = summarize(_rows([None, None]))
    assert s["n_paired"] == 0 and s["median_difference"] is None and s["wilcoxon_p"] is None
    assert s["sign_matches"] == 0 and s["agrees"] is False


def test_markdown_has_the_table_the_statistics_and_the_verdict():
    rows = _rows([0.05, 0.03, 0.08, -0.02, 0.01, 0.04, 0.06, 0.02, 0.07, None])
    rows[0][WITHOUT]["rtf"] = 0.8
    result = {"at_s": 150.0, "command": "benchmarks/live_ab.py", "robots": 2, "seeds": [r["seed"] for r in rows],
              "commit": "abc1234", "cpu": "Test CPU 3000", "cores": 2, "load_start": 1.5, "rows": rows,
              "summary": summarize(rows)}
    text = markdown(result)
    assert "CPU Test CPU 3000" in text and "commit abc1234" in text
    table = [ln for ln in text.splitlines() if ln.startswith("| 10000")]
    assert len(table) == 10 and table[0].startswith("| 1000000 | 65.0 | 60.0 | +5.0 | 1.00 / 0.80 | 8.0 / 2.0 |")
    assert "run_stack exited with code 1" in table[-1] and "| - |" in table[-1]
    assert "over 9 seeds: +4.0 points [95% CI" in text
    assert "Runs below RTF 0.9 (1000000 without)" in text
    assert mapping_lag_s(rows) == pytest.approx(6.0) and "a median 6.0 s of sim time later" in text
    verdict = text.strip().splitlines()[-1]
    assert verdict.startswith("Verdict: team coverage at 150 s is higher with the prediction on 8 of 10 seeds "
                              "(1 failed, counted as not matching)")
    assert "needed >= 7 of 10" in verdict and verdict.endswith("**agrees**")
    assert np.isfinite(result["summary"]["wilcoxon_p"])


def _result(rows, **kw):
    return {"at_s": 150.0, "command": "benchmarks/live_ab.py", "robots": 2, "seeds": [r["seed"] for r in rows],
            "commit": "abc1234", "cpu": "Test CPU 3000", "cores": 2, "load_start": 1.5, "rows": rows,
            "summary": summarize(rows)} | kw


def test_read_time_says_what_the_coverage_time_counts_from():
    assert read_time(150.0, "clock") == "at 150 s"
    assert read_time(60.0, "mapping") == "60 s after every robot was mapping"
    with pytest.raises(ValueError, match="align"):
        read_time(60.0, "wall")


def test_markdown_aligned_on_mapping_says_so_and_does_not_blame_the_start_up():
    rows = _rows([0.05, 0.03, -0.01])
    for r in rows:   # each run read at its own time: 150 s after its robots were mapping (8 s / 2 s)
        r[WITH]["read_at_s"], r[WITHOUT]["read_at_s"] = 158.0, 152.0
    text = markdown(_result(rows, align="mapping"))
    assert text.startswith("# Live A/B: team coverage 150 s of sim time after every robot was mapping, with and")
    assert "(`--align mapping`)" in text
    assert [ln for ln in text.splitlines() if ln.startswith("| 1000000")][0].startswith(
        "| 1000000 | 65.0 | 60.0 | +5.0 | 1.00 / 1.00 | 8.0 / 2.0 | 158.0 / 152.0 |")
    assert "a median 6.0 s of sim time later; the coverage is read from each run's own start" in text
    assert "head start" not in text
    assert text.strip().splitlines()[-1].startswith(
        "Verdict: team coverage 150 s after every robot was mapping is higher with the prediction on 2 of 3 seeds")


def test_markdown_of_a_result_without_align_reads_by_the_clock():
    text = markdown(_result(_rows([0.05])))          # written before --align existed
    assert text.startswith("# Live A/B: team coverage at 150 s of sim time,") and "(`--align clock`)" in text
    assert "That head start of the runs without it is part of the difference" in text
    assert "| 1000000 | 65.0 | 60.0 | +5.0 | 1.00 / 1.00 | 8.0 / 2.0 | - / - |" in text


def _series_run(reach_s: float | None, mapped: float = 2.0) -> dict:
    """A run whose coverage climbs linearly, reaching 0.8 at mapped + reach_s (never, with None)."""
    rate = 0.8 / reach_s if reach_s else 0.7 / 150.0
    series = [(mapped + t, min(0.95, rate * t)) for t in np.arange(0.0, 151.0, 0.5)]
    return {**_run(series[-1][1], mapped=mapped), "series": series, "read_at_s": mapped + 150.0}


def test_time_to_coverage_counts_from_the_alignment_and_censors_a_run_that_never_gets_there():
    assert time_to_coverage(_series_run(60.0, mapped=5.0)) == (pytest.approx(60.0), True)
    assert time_to_coverage(_series_run(60.0, mapped=5.0), align="clock") == (pytest.approx(65.0), True)
    assert time_to_coverage(_series_run(None)) == (pytest.approx(150.0), False)    # its whole driving time
    assert time_to_coverage(_run(None, error="stalled")) == (None, False)


def test_time_summary_pairs_by_seed_and_the_markdown_reports_it_before_the_verdict():
    rows = [seed_row(1_000_000 + k, _series_run(with_s), _series_run(without_s))
            for k, (with_s, without_s) in enumerate([(50, 80), (60, 70), (90, 85), (40, None)])]
    ts = time_summary(rows)
    assert ts["n_paired"] == 4 and ts["sooner_with"] == 3 and (ts["reached_with"], ts["reached_without"]) == (4, 3)
    assert ts["median_difference_s"] == pytest.approx(np.median([-30.0, -10.0, 5.0, -110.0]))
    text = markdown({"at_s": 150.0, "command": "benchmarks/live_ab.py", "robots": 2, "align": "mapping",
                     "seeds": [r["seed"] for r in rows], "commit": "abc1234", "cpu": "Test CPU", "cores": 2,
                     "load_start": 1.0, "rows": rows, "summary": summarize(rows)})
    assert "| 40 / >150 |" in text
    assert "sooner with the prediction on 3 of 4 seeds; median paired difference -20.0 s" in text
    assert text.strip().splitlines()[-1].startswith("Verdict:")
