"""Scripted deathmatch players on ``synth1``: walk to items, turn smoothly, fight, respawn.

Each player repeatedly picks the item that best serves its state (low health ->
health, no good weapon -> a weapon, armor below its cap -> armor), weighted by a
per-player taste and by walking distance, and walks there along the door graph
at ~300 qu/s (Quake II's run speed) with a small sideways sway, occasional
jumps, and a view that turns toward where it is going a little ahead of time.
When an opponent is close and on the same floor it may engage: look at it
(strafing while walking on), fire at the weapon's refire rate, hit with a
distance-dependent probability. Damage goes through armor as in baseq2; at
zero health the player lies dead ~2 s and respawns at a spawn point with a
blaster. The simulation is plain Python per frame over 2-3 players (cheap);
paths are resampled with numpy per leg.

Planted habits, so a learner has structure to find (the generating
probabilities; every player and demo shares them, as players of one map do):

* **Routes.** Between a room and an item spot the player chooses among the door
  routes up to ``ROUTE_SLACK`` (1.6) x the shortest. The habit depends on where
  the player came from (the room its previous leg started in) and what it is
  going for (the item spot): a fixed order of the alternatives per (previous
  room, room, goal), taken with probabilities ``HABIT_P`` = 0.75, 0.18, 0.07.
* **Motion by situation.** In a fight (an enemy in sight, engaged) the player
  runs on at half pace and strafes at ``STRAFE_SPEED`` (220 qu/s) sideways, up
  to ``LATERAL_MAX`` (40 qu) off its route; in corridors it runs straight (no
  sway); in rooms it sways.
  A player holding the Railgun (the state's ``has_weapon``) walks its legs at
  ``RAIL_PACE`` (0.7) x its pace: a sniper's care, visible in P(a | s).
* **Persistence.** A strafe keeps its direction from one frame to the next with
  probability ``STRAFE_KEEP`` (0.9), else turns: primitives persist over frames.
* **Needs before taste** (:meth:`Player.urge`). A player below ``HURT_HEALTH`` (70)
  health goes for the nearest available health item (by walking distance); one not
  hurt but below ``BARE_ARMOR`` (50) armor for the nearest armor (a shard too).
  Always, not by taste: when it chooses its next item, and at every room it enters on
  the way (a junction) if a fight left it in need since it chose (once the fight is
  over); and it walks there by the shortest route, not by its route habit. So the next move at a
  junction depends on the state, which the waypoints walked so far do not show: what
  ``bc``'s situation features are for. A player in no need chooses as before, with the
  same random draws; a task performer never follows a need (task demos are unchanged).

A player given a ``task`` (a list of item spots, :mod:`stages.synth.tasks`) walks
to them in that order instead of choosing, with the same habits, and bends its
legs around the other item spots (:func:`detour`): walking over an item takes it
in Quake II, and a task demo must show only the task's pickups.
"""

from __future__ import annotations

import math
import zlib

import numpy as np

from stages.demo.protocol import FRAME_TIME_S
from stages.learn.angles import wrap180

from .items import ITEM_KINDS, WEAPON_AMMO, WEAPONS
from .level import ITEM_SPOTS, SPAWNS, VIEW_HEIGHT, NavGraph, room_of, round_corners

HABIT_P = (0.75, 0.18, 0.07)
STRAFE_SPEED = 220.0  # qu/s
STRAFE_KEEP = 0.9
LATERAL_MAX = 40.0    # qu
RAIL_PACE = 0.7       # a player holding the Railgun walks at 0.7 x its pace
HURT_HEALTH = 70      # below it a player goes for the nearest health
BARE_ARMOR = 50       # below it (and not hurt) for the nearest armor
URGES = {"health": ("health",), "armor": ("armor", "shard")}  # need -> the item kinds that meet it
JUMP_SPEED = 270.0  # qu/s, baseq2 jump
GRAVITY = 800.0
PICKUP_REACH = 36.0
SIGHT = 900.0
PVS_RANGE = 1600.0


def habit(came_from: int, room: int, goal: int, n: int, rng: np.random.Generator) -> int:
    """Which of ``n`` route alternatives (cheapest first) a player takes: a fixed order per
    (previous room, room, goal spot), walked with probabilities ``HABIT_P``."""
    if n <= 1:
        return 0
    order = np.random.default_rng(zlib.crc32(f"{came_from}:{room}:{goal}".encode())).permutation(n)
    p = np.zeros(n)
    p[order[:len(HABIT_P)]] = HABIT_P[:n]
    return int(rng.choice(n, p=p / p.sum()))


DETOUR_CLEARANCE = 56.0  # qu a task performer keeps from items it is not going for
DETOUR_SPAN = 128.0      # qu of the leg before and after the item that the bend spans


def detour(route: np.ndarray, spots: np.ndarray, clearance: float = DETOUR_CLEARANCE,
           span: float = DETOUR_SPAN) -> np.ndarray:
    """Bend ``route`` sideways so it passes at least ~``clearance`` from each of ``spots``
    (floor points on its floor) at every close approach, smoothly over ``span`` qu either
    side; its two ends stay put, and spots at its start (where the player stands) are left
    alone."""
    if len(route) < 3 or not len(spots):
        return route
    xy = route[:, :2]
    s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))]
    tangent = np.gradient(xy, axis=0)
    tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-6)
    perp = np.stack([-tangent[:, 1], tangent[:, 0]], axis=1)
    ends = np.clip(np.minimum(s, s[-1] - s) / 32.0, 0.0, 1.0)
    out = route.copy()
    for spot in np.asarray(spots, float):
        d = out[:, :2] - spot[:2]  # as bent so far
        r = np.hypot(d[:, 0], d[:, 1])
        r[np.abs(route[:, 2] - spot[2]) >= 48] = np.inf
        if r[0] < clearance:
            continue
        padded = np.r_[np.inf, r, np.inf]
        for k in np.flatnonzero((r < clearance) & (r <= padded[:-2]) & (r < padded[2:])):
            lateral = float(d[k] @ perp[k])
            side = 1.0 if lateral >= 0 else -1.0
            w = np.cos(np.clip((s - s[k]) / span, -1.0, 1.0) * (np.pi / 2)) ** 2 * ends
            out[:, :2] += perp * (side * (clearance - abs(lateral)) * w)[:, None]
    return out


def resample(poly: np.ndarray, steps: np.ndarray) -> np.ndarray:
    """Points along ``poly`` at arc lengths 0, cumsum(steps)..., ending exactly at its end."""
    seg = np.linalg.norm(np.diff(poly, axis=0), axis=1)
    s = np.r_[0.0, np.cumsum(seg)]
    t = np.minimum(np.r_[0.0, np.cumsum(steps)], s[-1])
    n = int(np.searchsorted(t, s[-1])) + 1
    t = t[:n]
    t[-1] = s[-1]
    return np.stack([np.interp(t, s, poly[:, k]) for k in range(3)], axis=1)


class Player:
    """Mutable state of one scripted player (client ``client``)."""

    def __init__(self, client: int, rng: np.random.Generator) -> None:
        self.client = client
        self.rng = rng
        self.taste = {"health": rng.uniform(0.7, 1.6), "armor": rng.uniform(0.5, 2.0),
                      "weapon": rng.uniform(0.8, 2.0), "ammo": rng.uniform(0.3, 1.0),
                      "shard": rng.uniform(0.1, 0.4)}
        self.aggression = rng.uniform(0.15, 0.5)
        self.cruise = float(np.clip(rng.normal(300.0, 10.0), 270.0, 320.0))
        self.frags = 0
        self._nbuf, self._ni = [], 0
        self.task: list[int] | None = None  # item spots still to take, in order (task demos)
        self.spawn(rng.integers(len(SPAWNS)))

    # ---- life cycle ---------------------------------------------------

    def spawn(self, spawn: int) -> None:
        floor, yaw = SPAWNS[spawn]
        self.floor = np.asarray(floor, float)
        self.origin = self.floor + (0.0, 0.0, VIEW_HEIGHT)
        self.yaw, self.pitch, self.roll = float(yaw), 0.0, 0.0
        self.health, self.armor, self.armor_kind = 100, 0, None
        self.weapons = {"Blaster"}
        self.ammo = {"Shells": 0, "Rockets": 0, "Slugs": 0}
        self.weapon = "Blaster"
        self.alive, self.dead_for, self.killer = True, 0, None
        self.route, self.ri, self.pause, self.goal = None, 0, int(self.rng.integers(0, 4)), -1
        self.jump_t = -1
        self.enemy = None
        self.came_from = self.room = self.entered = room_of(self.floor)
        self.strafe, self.offset, self.rf = 0, np.zeros(2), 0.0
        self.refire = 0
        self.fire_t = 99
        self.delta_yaw = int(self.rng.integers(-32768, 32768))
        self.teleported = True
        self.just_landed = False

    def die(self, killer: Player | None) -> None:
        self.alive, self.dead_for, self.killer = False, 0, killer
        self.route, self.enemy, self.jump_t = None, None, -1

    # ---- planning -----------------------------------------------------

    def wants(self, spot: int) -> float:
        k = ITEM_KINDS[ITEM_SPOTS[spot].item]
        if k.kind == "health":
            return max(0.0, (k.limit - self.health) / 100.0)
        if k.kind == "armor":
            return max(0.0, (k.limit - self.armor) / k.limit)
        if k.kind == "shard":
            return 1.0 if self.armor < k.limit else 0.0
        if k.kind == "weapon":
            return 1.0 if k.item not in self.weapons else 0.3 * self.need_ammo(WEAPON_AMMO[k.item])
        return self.need_ammo(k.item) if any(WEAPON_AMMO.get(w) == k.item for w in self.weapons) \
            else 0.1

    def need_ammo(self, ammo: str) -> float:
        return max(0.0, 1.0 - self.ammo[ammo] / ITEM_KINDS[ammo].limit)

    def need(self) -> str | None:
        """What the state calls for (``URGES``), before any taste: health, armor or nothing."""
        if self.health < HURT_HEALTH:
            return "health"
        return "armor" if self.armor < BARE_ARMOR else None

    def urge(self, nav: NavGraph, available: np.ndarray, d: np.ndarray | None = None) -> int | None:
        """The nearest available spot (walking distance ``d`` per spot, else measured) of
        the kind the player needs, or None (no need, none available, or standing on it)."""
        need = self.need()
        if need is None:
            return None
        spots = [i for i, s in enumerate(ITEM_SPOTS)
                 if ITEM_KINDS[s.item].kind in URGES[need] and available[i]]
        if not spots:
            return None
        far = {i: float(d[i]) if d is not None else nav.distance(self.floor, ITEM_SPOTS[i].pos)
               for i in spots}
        spots = [i for i in spots if far[i] >= 1.0]
        return min(spots, key=lambda i: (far[i], i)) if spots else None

    def plan(self, nav: NavGraph, dist: dict, available: np.ndarray, goal: int | None = None) -> None:
        """Choose the next item to walk to (or walk to ``goal``) and lay out the leg frame by
        frame.

        A task performer takes its task's next spot (none left: it stands)."""
        if self.task is not None:
            if not self.task:
                return
            self.goal = self.task[0]
        else:
            self.goal = self._choose(nav, dist, available) if goal is None else goal
        goal = ITEM_SPOTS[self.goal].pos
        here_room = room_of(self.floor)
        if here_room != room_of(goal):
            options = nav.routes(self.floor, goal)
            doors = options[0] if self._urgent_leg() else \
                options[habit(self.came_from, here_room, self.goal, len(options), self.rng)]
        else:
            doors = None
        self.came_from, self.room = here_room, here_room
        poly = round_corners(nav.path(self.floor, goal, doors))
        length = np.linalg.norm(np.diff(poly, axis=0), axis=1).sum()
        pace = self.cruise * (RAIL_PACE if "Railgun" in self.weapons else 1.0)
        n = int(length / (pace * FRAME_TIME_S)) + 4
        wobble = np.convolve(self.rng.normal(0.0, 1.0, n + 4), np.ones(5) / 5, "valid")[:n]
        steps = pace * FRAME_TIME_S * (1.0 + 0.04 * wobble)
        steps[:2] *= (0.45, 0.8)  # start from standing
        route = resample(poly, steps)
        self.route = self._sway(route)
        if self.task is not None:
            others = [s.pos for i, s in enumerate(ITEM_SPOTS) if i != self.goal]
            self.route = detour(self.route, np.asarray(others, float))
        self.ri, self.rf = 0, 0.0

    def _choose(self, nav: NavGraph, dist: dict, available: np.ndarray) -> int:
        """The item spot that best serves the player's state (module docstring)."""
        here = tuple(self.floor.round(3))  # legs start at spots and spawns: a small cache
        if here not in dist:
            dist[here] = np.array([nav.distance(self.floor, s.pos) for s in ITEM_SPOTS])
        d = dist[here]
        urgent = self.urge(nav, available, d)
        if urgent is not None:
            return urgent
        score = np.array([self.taste[ITEM_KINDS[s.item].kind] * self.wants(i)
                          for i, s in enumerate(ITEM_SPOTS)])
        score = (score + 0.05) * np.where(available, 1.0, 0.15) / (1.0 + d / 700.0)
        score *= np.exp(self.rng.normal(0.0, 0.35, len(score)))
        score[d < 1.0] = -1.0  # not the spot we stand on
        return int(np.argmax(score))

    def _sway(self, route: np.ndarray) -> np.ndarray:
        """Sideways sway of up to ~10 qu, zero at both ends of the leg."""
        if len(route) < 4:
            return route
        d = np.gradient(route[:, :2], axis=0)
        norm = np.linalg.norm(d, axis=1, keepdims=True)
        perp = np.stack([-d[:, 1], d[:, 0]], axis=1) / np.maximum(norm, 1e-6)
        kernel = np.ones(9) / 9.0  # turn the sway direction gradually through corners
        perp = np.stack([np.convolve(np.pad(perp[:, k], 4, mode="edge"), kernel, "valid")
                         for k in (0, 1)], axis=1)
        s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(route[:, :2], axis=0), axis=1))]
        taper = np.clip(np.minimum(s, s[-1] - s) / 64.0, 0.0, 1.0)
        in_room = np.array([room_of(q) >= 0 for q in route], float)
        if len(in_room) >= 9:
            in_room = np.convolve(in_room, np.ones(9) / 9, "same")
        taper = taper * in_room  # straight runs in corridors
        amp = 10.0 * np.sin(2 * np.pi * s / self.rng.uniform(300, 600) + self.rng.uniform(0, 6.3))
        out = route.copy()
        out[:, :2] += perp * (amp * taper)[:, None]
        return out

    # ---- per frame ----------------------------------------------------

    def step(self, nav: NavGraph, dist: dict, available: np.ndarray) -> None:
        """Advance one 100 ms frame: move, jump, turn (alive) or lie and respawn (dead)."""
        self.teleported = False
        self.just_landed = False
        self.refire = max(0, self.refire - 1)
        self.fire_t += 1
        if not self.alive:
            self._step_dead()
            return
        rng = self.rng
        if self.route is None:
            if self.pause > 0:
                self.pause -= 1
            else:
                self.plan(nav, dist, available)
        if self.route is not None:
            self.rf += 0.5 if self.enemy is not None else 1.0  # a strafing fighter: half pace
            self.ri = int(self.rf)
            last = len(self.route) - 1
            w = self.rf - self.ri
            self.floor = ((1 - w) * self.route[min(self.ri, last)]
                          + w * self.route[min(self.ri + 1, last)])
            if self.ri >= last:
                self.route, self.pause = None, int(rng.integers(0, 6))
            else:
                self._at_junction(nav, available)
        z = self.floor[2] + VIEW_HEIGHT
        if self.jump_t < 0 and self.route is not None and rng.random() < 0.008 \
                and self.ri > 1 and abs(self.route[self.ri][2] - self.route[self.ri - 1][2]) < 1:
            self.jump_t = 0
        if self.jump_t >= 0:
            self.jump_t += 1
            t = self.jump_t * FRAME_TIME_S
            h = JUMP_SPEED * t - 0.5 * GRAVITY * t * t
            if h <= 0:
                self.jump_t, self.just_landed = -1, True
            else:
                z += h
        self.origin = np.array([self.floor[0], self.floor[1], z])
        self._strafe()
        self._turn()

    def _urgent_leg(self) -> bool:
        """Whether this leg answers a need (its goal meets it): walked by the shortest route."""
        need = self.need()
        return self.task is None and need is not None \
            and ITEM_KINDS[ITEM_SPOTS[self.goal].item].kind in URGES[need]

    def _at_junction(self, nav: NavGraph, available: np.ndarray) -> None:
        """Entering a room on the way: a player whose need arose since it chose its goal
        (a fight) turns for the nearest item that meets it (module docstring); one still
        fighting there turns when the fight ends (a turn mid-strafe would jump)."""
        here = room_of(self.floor)
        if here < 0 or here == self.entered or self.enemy is not None:
            return
        self.entered = here
        need = self.need()
        if self.task is not None or need is None \
                or ITEM_KINDS[ITEM_SPOTS[self.goal].item].kind in URGES[need]:
            return
        urgent = self.urge(nav, available)
        if urgent is not None:
            self.plan(nav, {}, available, goal=urgent)

    def _strafe(self) -> None:
        """Fights: sideways steps off the route, persisting frame to frame (module docstring).

        The offset is a world-space vector moved by at most ``STRAFE_SPEED`` a frame,
        so a corner of the route never makes it jump."""
        fighting = self.enemy is not None and self.route is not None
        if fighting:
            if self.strafe == 0 or self.rng.random() > STRAFE_KEEP:
                self.strafe = 1 if self.rng.random() < 0.5 else -1
            d = self.route[min(self.ri + 1, len(self.route) - 1)] - self.route[max(self.ri - 1, 0)]
            norm = math.hypot(d[0], d[1])
            if norm > 1e-6:
                side = np.array([-d[1] / norm, d[0] / norm]) * self.strafe
                nxt = self.offset + side * STRAFE_SPEED * FRAME_TIME_S
                if np.hypot(*nxt) > LATERAL_MAX:  # at the edge: step back the other way
                    self.strafe = -self.strafe
                    nxt = self.offset - side * STRAFE_SPEED * FRAME_TIME_S
                self.offset = nxt
        else:
            self.strafe = 0
            self.offset = self.offset * 0.9
        self.origin = self.origin + np.array([self.offset[0], self.offset[1], 0.0])

    def _turn(self) -> None:
        if self.enemy is not None:
            d = self.enemy.origin - self.origin
            want_yaw = math.degrees(math.atan2(d[1], d[0]))
            want_pitch = -math.degrees(math.atan2(d[2], math.hypot(d[0], d[1])))
        elif self.route is not None:
            ahead = self.route[min(self.ri + 3, len(self.route) - 1)] - self.floor
            if math.hypot(ahead[0], ahead[1]) > 1.0:
                want_yaw = math.degrees(math.atan2(ahead[1], ahead[0]))
                want_pitch = -0.6 * math.degrees(math.atan2(ahead[2], math.hypot(ahead[0], ahead[1])))
            else:
                want_yaw, want_pitch = self.yaw, 0.0
        else:  # standing: look around slowly
            a, b = self._noise()
            want_yaw, want_pitch = self.yaw + 25.0 * a, 4.0 * b
        err = wrap180(want_yaw - self.yaw)
        jitter_yaw, jitter_pitch = self._noise()
        self.yaw = wrap180(self.yaw + min(40.0, max(-40.0, 0.45 * err)) + 0.6 * jitter_yaw)
        self.pitch = min(80.0, max(-80.0, self.pitch + 0.3 * (want_pitch - self.pitch)
                                   + 0.4 * jitter_pitch))
        self.roll = 0.0

    def _noise(self) -> tuple[float, float]:
        """Two standard normals, drawn from the player's stream in batches (fast)."""
        if self._ni >= len(self._nbuf):
            self._nbuf, self._ni = self.rng.normal(size=(256, 2)).tolist(), 0
        self._ni += 1
        return self._nbuf[self._ni - 1]

    def _step_dead(self) -> None:
        self.dead_for += 1
        self.origin = self.floor + (0.0, 0.0, VIEW_HEIGHT)  # the body drops to the floor
        self.pitch += 0.5 * (-15.0 - self.pitch)
        self.roll += 0.5 * (40.0 - self.roll)
        if self.killer is not None and self.killer is not self:
            d = self.killer.origin - self.origin
            self.yaw = wrap180(self.yaw + 0.5 * wrap180(math.degrees(math.atan2(d[1], d[0])) - self.yaw))

    def respawn_due(self) -> bool:
        return not self.alive and self.dead_for >= 18

    # ---- items and combat ---------------------------------------------

    def pick_up(self, spot: int) -> bool:
        """Apply item ``spot`` if this player takes it (baseq2 rules, simplified)."""
        k = ITEM_KINDS[ITEM_SPOTS[spot].item]
        if k.kind == "health":
            if self.health >= k.limit:
                return False
            self.health = min(k.limit, self.health + k.amount)
        elif k.kind in ("armor", "shard"):
            if k.kind == "armor" and self.armor >= k.limit:
                return False
            self.armor = min(k.limit, self.armor + k.amount)
            if k.kind == "armor" and (self.armor_kind is None
                                      or k.protection >= ITEM_KINDS[self.armor_kind].protection):
                self.armor_kind = k.item
            self.armor_kind = self.armor_kind or "Jacket Armor"
        elif k.kind == "weapon":
            ammo = WEAPON_AMMO[k.item]
            self.ammo[ammo] = min(ITEM_KINDS[ammo].limit, self.ammo[ammo] + k.amount)
            new = k.item not in self.weapons
            self.weapons.add(k.item)
            if new and WEAPONS[k.item].rank > WEAPONS[self.weapon].rank:
                self.weapon = k.item
        else:
            if self.ammo[k.item] >= k.limit:
                return False
            self.ammo[k.item] = min(k.limit, self.ammo[k.item] + k.amount)
        return True

    def take_damage(self, damage: int) -> None:
        if self.armor_kind is not None and self.armor > 0:
            save = min(self.armor, int(math.ceil(damage * ITEM_KINDS[self.armor_kind].protection)))
            self.armor -= save
            damage -= save
            if self.armor == 0:
                self.armor_kind = None
        self.health -= damage

    def best_weapon(self) -> str:
        usable = [w for w in self.weapons if WEAPONS[w].ammo is None or self.ammo[WEAPONS[w].ammo] > 0]
        return max(usable, key=lambda w: WEAPONS[w].rank)
