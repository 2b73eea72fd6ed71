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
