import pytest

from pipeline.errors import PipelineError
from pipeline.plan import downstream, plan, registry

from .toy import STAGES


def test_plan_is_upstream_first_and_minimal():
    reg = registry(STAGES)
    assert plan(reg, ["scale"]) == ["load", "scale"]
    assert plan(reg, []) == ["load", "scale", "sum"]
    assert plan(reg, ["sum", "load"]) == ["load", "scale", "sum"]


def test_unknown_stage_is_a_user_error():
    with pytest.raises(PipelineError, match="unknown stage 'nope'"):
        plan(registry(STAGES), ["nope"])


def test_downstream():
    assert downstream(registry(STAGES), "scale") == ["sum"]
    assert downstream(registry(STAGES), "load") == ["scale", "sum"]
