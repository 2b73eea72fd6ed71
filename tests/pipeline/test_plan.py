from dataclasses import replace

import pytest

from pipeline.errors import PipelineError
from pipeline.plan import downstream, plan, registry

from .toy import STAGES


def test_plan_is_upstream_first_and_minimal():
    reg = registry(STAGES)
    assert plan(reg, ["scale"]) == ["load", "scale"]
    assert plan(reg, []) == ["load", "scale", "sum"]
    assert plan(reg, ["sum", "load"]) == ["load", "scale", "sum"]


def test_opt_in_stage_runs_only_when_named():
    extra = replace(STAGES[2], name="extra", upstream=("scale",), default=False)
    reg = registry(STAGES + (extra,))
    assert plan(reg, []) == ["load", "scale", "sum"]
    assert plan(reg, ["extra"]) == ["load", "scale", "extra"]
    assert plan(reg, ["sum", "extra"]) == ["load", "scale", "sum", "extra"]
    assert downstream(reg, "scale") == ["sum", "extra"]


def test_unknown_stage_is_a_user_error():
    with pytest.raises(PipelineError, match="unknown stage 'nope'"):
        plan(registry(STAGES), ["nope"])


def test_downstream():
    assert downstream(registry(STAGES), "scale") == ["sum"]
    assert downstream(registry(STAGES), "load") == ["scale", "sum"]
