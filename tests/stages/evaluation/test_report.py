from stages.evaluation.report import merge_warnings


def test_fold_warnings_merge_into_one_line_with_ranges():
    folds = [f"cluster: map synth1: {n} distinct situation rows in {f} frames; fitting {n}"
             for n, f in ((97, 11905), (99, 11905), (99, 11943))]
    assert merge_warnings(folds) == [
        "cluster: map synth1: 97-99 distinct situation rows in 11905-11943 frames; fitting 97-99 (x3)"]


def test_different_causes_and_map_names_stay_apart():
    ws = ["q2dm1: 3 spawn positions", "q2dm2: 3 spawn positions", "tail 0.5 of x", "tail 1.25 of x",
          "same", "same"]
    assert merge_warnings(ws) == ["q2dm1: 3 spawn positions", "q2dm2: 3 spawn positions",
                                  "same (x2)", "tail 0.5-1.25 of x (x2)"]


def test_recommendation_keeps_graph2_unless_a_model_beats_it():
    import polars as pl

    from stages.evaluation.report import recommendation

    def tables(verdict: str, lo: float, hi: float):
        metrics = pl.DataFrame({"map": "m", "test_demo": "all", "metric": "next_waypoint_nll",
                                "model": ["graph2", "ppm", "bc", "entropy_rate"],
                                "value": [1.0, 0.9, 1.2, 1.5]})
        comp = pl.DataFrame({"map": "m", "metric": "next_waypoint_nll", "model": ["ppm", "ppm"],
                             "baseline": ["graph2", "entropy_rate"], "diff": [-0.1, -0.6],
                             "ci_low": [lo, -0.8], "ci_high": [hi, -0.4],
                             "verdict": [verdict, "better"]})
        return metrics, comp

    text = recommendation(*tables("better", -0.2, -0.05), "m")
    assert "**ppm**" in text and "better -0.60" in text  # its gap to the floor
    assert 'next_waypoint.distribution("ppm"' in text  # where a bot finds it
    text = recommendation(*tables("within noise", -0.2, 0.05), "m")
    assert "**graph2**" in text and "ppm (0.90), does not beat it" in text
    assert "graph2 is not exported" in text and "`waypoint_transitions2` table" in text
    assert "fold's own fit" in recommendation(*tables("better", -0.2, -0.05), "m")
