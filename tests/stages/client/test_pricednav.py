"""``stages.client.pricednav``: the task bots' routes with failed moves priced once."""

from __future__ import annotations

import numpy as np

from stages.client.navigate import Navigator
from stages.client.pricednav import PricedNavigator


def test_a_priced_navigator_routes_as_the_navigator_pricing_each_failed_move_once():
    """The same routes as ``Navigator.route`` with the same failed moves and avoided nodes,
    on a random grid; the moves priced once however many routes use the list, the new ones
    of a grown list alone, all again for a new (shorter) list."""
    rng = np.random.default_rng(7)
    side = 12
    xyz = np.array([[32.0 * i, 32.0 * j, 0.0] for i in range(side) for j in range(side)])
    src, dst = [], []
    for i in range(side * side):
        for j in (i + 1, i + side):
            if j < side * side and (j != i + 1 or j % side):
                src += [i, j]
                dst += [j, i]
    length = np.linalg.norm(xyz[src] - xyz[dst], axis=1) * rng.uniform(1.0, 1.5, len(src))
    nav = Navigator(xyz, np.array(src), np.array(dst), length, ["walk"] * len(src))
    priced = PricedNavigator(nav)
    pairs = list(zip(src, dst))
    failed = [pairs[k] for k in rng.choice(len(pairs), 40, replace=False)]
    differ = 0
    for trial in range(30):
        a, b = xyz[rng.integers(len(xyz))], xyz[rng.integers(len(xyz))]
        avoid = rng.integers(len(xyz), size=3).tolist() if trial % 2 else []
        want, got = nav.route(a, b, avoid, failed), priced.route(a, b, avoid, failed)
        assert (want is None) == (got is None)
        if want is not None:
            assert want.nodes.tolist() == got.nodes.tolist() and want.kinds == got.kinds
            assert abs(want.length - got.length) < 1e-9
            differ += want.nodes.tolist() != nav.route(a, b).nodes.tolist()
    assert differ >= 5  # the failed moves and avoided nodes did change routes
    assert priced.priced_edges == len(set(failed))  # once, for 30 routes
    n0 = priced.priced_edges
    a, b = xyz[0], xyz[-1]
    way = nav.route(a, b).nodes.tolist()
    failed.append((way[0], way[1]))  # the life failed a move of that route: appended
    assert priced.route(a, b, (), failed).nodes.tolist() == nav.route(a, b, (), failed).nodes.tolist()
    assert priced.route(a, b, (), failed).nodes.tolist() != way
    assert priced.priced_edges == n0 + ((way[0], way[1]) not in failed[:-1])
    fewer = failed[:5]  # another list: priced afresh
    assert priced.route(a, b, (), fewer).nodes.tolist() == nav.route(a, b, (), fewer).nodes.tolist()
    assert priced.priced_edges == n0 + 1 + len(set(fewer))
    assert nav.route(a, b).nodes.tolist() == priced.route(a, b).nodes.tolist()


def test_the_task_bots_leg_driver_routes_on_a_priced_navigator():
    from types import SimpleNamespace

    from stages.client.knowledge import Knowledge
    from stages.client.paperbot import TaskBot, task_knowledge

    from test_bot import LineField

    f = LineField()
    base = Knowledge(SimpleNamespace(potential_field=f, policy=None), "m", f.coords_)
    base.nav = Navigator(f.coords_, np.array([0, 1]), np.array([1, 2]), np.array([100.0, 100.0]),
                         ["walk", "walk"])
    bot = TaskBot(task_knowledge(base, f, None, 1, {}))
    assert isinstance(bot.driver.nav, PricedNavigator)
