"""The planted state-dependent choice: players in need go for the nearest item that meets it
(issue 33), so a next-move model can only predict it from the state."""

from __future__ import annotations

import numpy as np
import pytest

from stages.synth import players as P
from stages.synth import simulate as S
from stages.synth.corpus import NAMES
from stages.synth.items import ITEM_KINDS
from stages.synth.level import ITEM_SPOTS, NavGraph


def _matches(n: int = 10, frames: int = 1500):
    """The simulation logs of the embedded corpus's matches (seed (0, i), 2 or 3 players)."""
    for i in range(n):
        rng = np.random.default_rng([0, i])  # as synth_frames draws them
        players = 2 + i % 2
        names = [NAMES[k] for k in rng.permutation(len(NAMES))[:players]]
        yield S.simulate(rng, frames, names), players


def _next_pickup_by_need() -> dict[str, np.ndarray]:
    """Per living frame, by the need its state calls for (health, armor, none): the kind of
    the next item the player takes in this life."""
    out: dict[str, list] = {"health": [], "armor": [], "none": []}
    for log, players in _matches():
        for c in range(players):
            picks = [(t, ITEM_KINDS[item].kind) for t, cl, _k, item, *_ in log.pickups if cl == c]
            ts = np.array([t for t, _ in picks], np.int64)
            kinds = np.array([k for _, k in picks])
            kinds = np.where(kinds == "shard", "armor", kinds)  # a shard is armor (bc counts it so)
            alive = log.alive[:, c]
            life = np.cumsum(np.r_[0, np.diff(alive.astype(int)) == 1])
            t = np.flatnonzero(alive)
            j = np.searchsorted(ts, t, side="right")
            t, j = t[j < len(ts)], j[j < len(ts)]
            same = life[ts[j]] == life[t]
            t, j = t[same], j[same]
            need = np.where(log.health[t, c] < P.HURT_HEALTH, "health",
                            np.where(log.armor[t, c] < P.BARE_ARMOR, "armor", "none"))
            for k in out:
                out[k].append(kinds[j[need == k]])
    return {k: np.concatenate(v) for k, v in out.items()}


def test_players_in_need_go_for_what_they_need_as_planted(monkeypatch):
    """On the embedded matches (the shares of frames measured; a shard counts as armor, as
    ``bc``'s features count it): hurt (< 70 health), the next item is a health 0.82, without
    the plant 0.39; bare (< 50 armor), an armor 0.85, without 0.56; in no need a health 0.21
    and an armor 0.22. The choice depends on the state because of the plant."""
    planted = _next_pickup_by_need()
    assert len(planted["health"]) > 500 and len(planted["armor"]) > 3000
    assert (planted["health"] == "health").mean() > 0.75
    assert (planted["armor"] == "armor").mean() > 0.75
    assert (planted["none"] == "health").mean() < 0.3 and (planted["none"] == "armor").mean() < 0.3
    monkeypatch.setattr(P.Player, "need", lambda self: None)  # the plant off
    before = _next_pickup_by_need()
    assert (before["health"] == "health").mean() < 0.5
    assert (before["armor"] == "armor").mean() < 0.65


def _walker(health: float, armor: float) -> tuple[P.Player, NavGraph, np.ndarray, int]:
    """A player in the west room laid out to walk to the Rocket Launcher in the east."""
    nav = NavGraph()
    p = P.Player(0, np.random.default_rng(0))
    p.spawn(0)  # the west room
    p.health, p.armor = health, armor
    available = np.ones(len(ITEM_SPOTS), bool)
    rocket = next(i for i, s in enumerate(ITEM_SPOTS) if s.item == "Rocket Launcher")
    p.plan(nav, {}, available, goal=rocket)
    return p, nav, available, rocket


def test_a_hurt_player_turns_for_health_at_the_next_room():
    """Hit to 30 health in the corridor out of the west room: entering the next room it heads
    for the nearest Health instead of the Rocket Launcher."""
    p, nav, available, rocket = _walker(100, 100)
    health = {i for i, s in enumerate(ITEM_SPOTS) if ITEM_KINDS[s.item].kind == "health"}
    for _ in range(400):
        if p.health == 100 and P.room_of(p.floor) < 0:  # in the corridor: the fight
            p.health = 30
        p.step(nav, {}, available)
        if p.goal != rocket or p.route is None:
            break
    assert p.goal in health
    want = min(health, key=lambda i: nav.distance(p.floor, ITEM_SPOTS[i].pos))
    assert p.goal == want and P.room_of(p.floor) >= 0  # chosen in the room it entered


@pytest.mark.parametrize("health, armor", [(100, 100), (70, 50)])
def test_a_player_in_no_need_keeps_its_goal(health, armor):
    p, nav, available, rocket = _walker(health, armor)
    while p.route is not None:
        p.step(nav, {}, available)
        assert p.goal == rocket
