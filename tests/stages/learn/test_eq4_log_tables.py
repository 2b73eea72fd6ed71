"""eq. 4's log factors from the policy's log tables equal those from a log per step."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import polars as pl

from stages.learn import eq4


def test_factors_from_log_tables_equal_the_per_step_logs():
    rng = np.random.default_rng(0)
    ns, k = 7, 5
    src, dst = np.divmod(np.sort(rng.choice(ns * ns, 20, replace=False)), ns)
    fwd = rng.dirichlet(np.ones(k), size=len(src))
    fwd[rng.random(fwd.shape) < 0.2] = 0.0  # zero factors: log 0 is -1000 on both paths
    given = rng.dirichlet(np.ones(k), size=ns)
    given[0, 1] = 0.0
    policy = SimpleNamespace(n_states_=ns, n_primitives_=k, fallback_=np.arange(ns)[::-1].copy(),
                             edge_src_=src, edge_dst_=dst, forward_=fwd, given_state_=given,
                             given_prev_=rng.dirichlet(np.ones(k), size=k), prior_=rng.random(k) + 0.1)
    n = 400  # pairs on and off the state graph, states outside it (fallbacks)
    steps = pl.DataFrame({"state": rng.integers(-1, ns + 1, n), "next_state": rng.integers(0, ns, n),
                          "prev_action": rng.integers(0, k, n)})
    direct = eq4.factors(policy, steps)
    gathered = eq4.factors(policy, steps, eq4.log_tables(policy))
    assert (direct == -1e3).any() and np.array_equal(direct, gathered)
