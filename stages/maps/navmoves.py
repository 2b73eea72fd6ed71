"""The moves of the navigation graph, tested with box traces (numba, over arrays).

A node is where a player can stand: its box fits and a floor with a walkable
normal (z >= ``MIN_WALK_NORMAL``, pmove's rule) lies just below. An edge is a
move the player's physics allows, checked by sweeping the player box the way
pmove moves it, in ``SUBSTEP_QU`` pieces:

* **walk**: along the straight line, sliding up walkable slopes;
* **step**: as a walk, but some piece is blocked by a wall no higher than
  ``STEP_QU`` (a stair): the box is lifted, moved and put down (PM_StepSlideMove);
* **drop**: as a walk, but the floor ends and the box falls more than
  ``STEP_QU`` (at most ``MAX_DROP_QU``, beyond which falling hurts) onto the
  floor below;
* **jump**: the arc of a running jump (``JUMP_SPEED`` up, ``RUN_SPEED`` at
  most forwards, ``GRAVITY``) as pmove integrates it over ``COMMAND_S``-long
  usercmds (our client jumps with four 25-ms commands per server frame: an
  apex of 42.25 qu; one 100-ms command a frame would give 33, a continuous
  arc 45.6), swept one command at a time, for a gap a walk falls into; or,
  onto a ledge, up to the apex, across (pmove steps up ``STEP_QU`` in the air
  too when a floor is there) and down onto it;
* **ladder** (built in :mod:`stages.maps.navgraph`): up or down along a
  ``CONTENTS_LADDER`` brush;
* **swim** (:mod:`stages.maps.navswim`): out of water onto a bank by pmove's water jump,
  or up an underwater step;
* **door** and **teleport** (:mod:`stages.maps.navgraph`, from
  :mod:`stages.maps.brushents`): a walk through a door that opens on touch (wait
  for it), a step into a teleporter (come out at its destination).

These are what a player can do, not a replay of pmove frame by frame: air
control, friction and ducking are left out (pmove's own numbers are in
``stages/client``'s tests against the real server).
"""

from __future__ import annotations

import numba
import numpy as np

from .collision import PLAYER_MAXS, PLAYER_MINS, Hull
from .formats import MASK_PLAYERSOLID
from .tracekernels import trace_all

STEP_QU = 18.0          # pmove's STEPSIZE
MIN_WALK_NORMAL = 0.7   # pmove: a floor's normal z at least this
SUBSTEP_QU = 8.0
MAX_DROP_QU = 256.0
GRAVITY = 800.0         # sv_gravity
JUMP_SPEED = 270.0      # pmove's jump: upward velocity
RUN_SPEED = 300.0       # pm_maxspeed
COMMAND_S = 0.025      # a jump is sent as 25-ms usercmds, four per server frame
ARRIVE_QU = 4.0         # a move ends on its target when this close in height
MAX_ARC_COMMANDS = 160


def _apex(dt: float) -> float:
    """Highest point of a jump as pmove moves it: gravity first, then the move, per command."""
    z, v, top = 0.0, JUMP_SPEED, 0.0
    while v > 0:
        v -= GRAVITY * dt
        z += v * dt
        top = max(top, z)
    return top


JUMP_APEX_QU = _apex(COMMAND_S)  # 42.25 qu for 25-ms commands
FAIL, WALK, STEP, DROP, JUMP, LADDER, DOOR, TELEPORT, SWIM = 0, 1, 2, 3, 4, 5, 6, 7, 8
KINDS = ("none", "walk", "step", "drop", "jump", "ladder", "door", "teleport", "swim")
LEDGE_QU = JUMP_APEX_QU + STEP_QU - ARRIVE_QU  # highest ledge a jump reaches


class _Tracer:
    """Scratch state of the compiled traces, built once per hull."""

    def __init__(self, hull: Hull) -> None:
        self.args = hull.kernel_args()
        self.head = hull.headnode
        self.seen = np.full(len(hull.brush_count), -1, np.int64)
        self.stamp = np.zeros(1, np.int64)
        depth = 2 * len(hull.node_plane) + 2
        self.stack = np.empty((depth, 8))
        self.nums = np.empty(max(depth, 1026), np.int64)


@numba.njit(cache=True)
def _sweep(H, head, p1, p2, mins, maxs, seen, stamp, stack, nums, res):
    """One player-solid trace into ``res`` (fraction, normal, startsolid, allsolid, contents)."""
    stamp[0] += 1
    # H is Hull.kernel_args(), in trace_all's order (as box_trace passes it)
    trace_all(p1, p2, mins, maxs, MASK_PLAYERSOLID, head, *H, seen, stamp[0], stack, nums, res)


@numba.njit(cache=True)
def _at(p1, p2, f):
    return p1 + f * (p2 - p1)


@numba.njit(cache=True)
def _stand(H, head, cand, mins, maxs, seen, stamp, stack, nums, out, ok):
    """Each candidate floor point -> the origin of a player standing on it (or near it: the
    box is nudged up to 16 qu from a wall), with a walkable floor under the box and the box
    clear of every brush (a position test, as pmove's)."""
    res = np.empty(7)
    offs = np.array([[0.0, 0.0], [8.0, 0.0], [-8.0, 0.0], [0.0, 8.0], [0.0, -8.0],
                     [16.0, 0.0], [-16.0, 0.0], [0.0, 16.0], [0.0, -16.0]])
    for i in range(cand.shape[0]):
        ok[i] = False
        for k in range(offs.shape[0]):
            for lift in (2.0, STEP_QU):
                top = np.array([cand[i, 0] + offs[k, 0], cand[i, 1] + offs[k, 1],
                                cand[i, 2] - mins[2] + lift])
                bottom = top.copy()
                bottom[2] -= lift + STEP_QU
                _sweep(H, head, top, bottom, mins, maxs, seen, stamp, stack, nums, res)
                if res[4] == 0.0 and res[0] < 1.0 and res[3] >= MIN_WALK_NORMAL:
                    land = _at(top, bottom, res[0])
                    # a sweep along a wall the box just touches is clear, a position test there
                    # is not (nor is pmove's PM_GoodPosition): nudge on
                    _sweep(H, head, land, land, mins, maxs, seen, stamp, stack, nums, res)
                    if res[4] == 0.0:
                        out[i] = land
                        ok[i] = True
                        break
            if ok[i]:
                break


@numba.njit(cache=True)
def _ground(H, head, p, depth, mins, maxs, seen, stamp, stack, nums, res):
    """Trace down ``depth`` from p: (landing point, found a walkable floor)."""
    q = p.copy()
    q[2] -= depth
    _sweep(H, head, p, q, mins, maxs, seen, stamp, stack, nums, res)
    return _at(p, q, res[0]), res[0] < 1.0 and res[3] >= MIN_WALK_NORMAL and res[4] == 0.0


@numba.njit(cache=True)
def _walk(H, head, a, b, mins, maxs, seen, stamp, stack, nums):
    """Walk from origin a towards b in pieces; the kind of move, or FAIL."""
    res = np.empty(7)
    pos = a.copy()
    d = b[:2] - a[:2]
    total = np.sqrt(d[0] ** 2 + d[1] ** 2)
    if total == 0.0:
        return FAIL
    d /= total
    done, kind = 0.0, WALK
    while done < total:
        piece = min(SUBSTEP_QU, total - done)
        done += piece
        target = np.array([a[0] + d[0] * done, a[1] + d[1] * done, pos[2]])
        _sweep(H, head, pos, target, mins, maxs, seen, stamp, stack, nums, res)
        if res[4] != 0.0:
            return FAIL
        if res[0] < 1.0:  # blocked: a slope or a stair; lift, move, put down
            steep = res[3] < MIN_WALK_NORMAL
            up = pos.copy()
            up[2] += STEP_QU
            _sweep(H, head, pos, up, mins, maxs, seen, stamp, stack, nums, res)
            up = _at(pos, up, res[0])
            moved = np.array([target[0], target[1], up[2]])
            _sweep(H, head, up, moved, mins, maxs, seen, stamp, stack, nums, res)
            if res[0] < 1.0 or res[4] != 0.0:
                return FAIL
            land, found = _ground(H, head, moved, up[2] - pos[2] + STEP_QU, mins, maxs, seen,
                                  stamp, stack, nums, res)
            if not found:
                return FAIL
            if steep and kind == WALK:
                kind = STEP
            pos = land
            continue
        pos = target
        land, found = _ground(H, head, pos, STEP_QU, mins, maxs, seen, stamp, stack, nums, res)
        if found:
            pos = land
            continue
        land, found = _ground(H, head, pos, MAX_DROP_QU, mins, maxs, seen, stamp, stack, nums, res)
        if not found:
            return FAIL
        pos = land
        kind = DROP
    if abs(pos[2] - b[2]) > ARRIVE_QU or abs(pos[0] - b[0]) > 1.0 or abs(pos[1] - b[1]) > 1.0:
        return FAIL
    return kind


@numba.njit(cache=True)
def _onto_ledge(H, head, a, b, mins, maxs, seen, stamp, stack, nums):
    """Up to the jump's apex, across to above b (stepping up once more), down onto b."""
    res = np.empty(7)
    up = a.copy()
    up[2] += JUMP_APEX_QU
    _sweep(H, head, a, up, mins, maxs, seen, stamp, stack, nums, res)
    if res[4] != 0.0:
        return False
    up = _at(a, up, res[0])
    over = np.array([b[0], b[1], up[2]])
    _sweep(H, head, up, over, mins, maxs, seen, stamp, stack, nums, res)
    if res[0] < 1.0:
        lift = up.copy()
        lift[2] += STEP_QU
        _sweep(H, head, up, lift, mins, maxs, seen, stamp, stack, nums, res)
        lift = _at(up, lift, res[0])
        over = np.array([b[0], b[1], lift[2]])
        _sweep(H, head, lift, over, mins, maxs, seen, stamp, stack, nums, res)
        if res[0] < 1.0 or res[4] != 0.0:
            return False
    land, found = _ground(H, head, over, over[2] - b[2] + 2 * ARRIVE_QU, mins, maxs, seen, stamp,
                          stack, nums, res)
    return found and abs(land[2] - b[2]) <= ARRIVE_QU


@numba.njit(cache=True)
def _jump(H, head, a, b, mins, maxs, seen, stamp, stack, nums):
    """A running jump from a lands on b: its arc, or onto a ledge above."""
    res = np.empty(7)
    dz = b[2] - a[2]
    if dz > LEDGE_QU:
        return False
    if dz > JUMP_APEX_QU - 2.0:
        return _onto_ledge(H, head, a, b, mins, maxs, seen, stamp, stack, nums)
    dist = np.sqrt((b[0] - a[0]) ** 2 + (b[1] - a[1]) ** 2)
    heights = np.zeros(MAX_ARC_COMMANDS + 1)
    z, v, n = 0.0, JUMP_SPEED, 0
    while n < MAX_ARC_COMMANDS:  # commands until the arc comes back down to b's height
        v -= GRAVITY * COMMAND_S
        z += v * COMMAND_S
        n += 1
        heights[n] = z
        if v < 0 and z <= dz:
            break
    if not (v < 0 and z <= dz) or dist / (n * COMMAND_S) > RUN_SPEED:
        return False
    pos = a.copy()
    for k in range(1, n + 1):
        nxt = np.array([a[0] + (b[0] - a[0]) * k / n, a[1] + (b[1] - a[1]) * k / n,
                        a[2] + heights[k]])
        if k == n:
            nxt[2] = b[2] + 1.0
        _sweep(H, head, pos, nxt, mins, maxs, seen, stamp, stack, nums, res)
        if res[4] != 0.0:
            return False
        if res[0] < 1.0:  # landed early: fine when on a floor at b's height near b
            stop = _at(pos, nxt, res[0])
            if (res[3] >= MIN_WALK_NORMAL and abs(stop[2] - b[2]) <= ARRIVE_QU
                    and (stop[0] - b[0]) ** 2 + (stop[1] - b[1]) ** 2 <= 16.0 ** 2):
                return True
            return dz > 0 and _onto_ledge(H, head, a, b, mins, maxs, seen, stamp, stack, nums)
        pos = nxt
    land, found = _ground(H, head, pos, 2 * ARRIVE_QU, mins, maxs, seen, stamp, stack, nums, res)
    return found and abs(land[2] - b[2]) <= ARRIVE_QU


def jump_speed(dist: float, dz: float, run_up_s: float = 0.0) -> float:
    """The horizontal speed (qu/s) a jump edge of ``dist`` qu across and ``dz`` up was checked
    with: across in the time the arc takes to come back down to ``dz`` (``_jump``'s arc), at
    most ``RUN_SPEED``; a ledge above the arc's reach is crossed at ``RUN_SPEED``. Pmove keeps
    the speed of the take-off in the air (no air acceleration), so a jumper must choose it on
    the ground: faster overshoots b, slower falls short. ``run_up_s``: seconds run at that
    speed before the take-off, part of the distance."""
    if dz > JUMP_APEX_QU - 2.0:
        return RUN_SPEED
    z, v, n = 0.0, JUMP_SPEED, 0
    while n < MAX_ARC_COMMANDS:
        v -= GRAVITY * COMMAND_S
        z += v * COMMAND_S
        n += 1
        if v < 0 and z <= dz:
            break
    return float(min(dist / (n * COMMAND_S + run_up_s), RUN_SPEED))


@numba.njit(cache=True)
def _moves(H, head, a, b, try_jump, mins, maxs, seen, stamp, stack, nums, kind):
    for i in range(a.shape[0]):
        kind[i] = _walk(H, head, a[i], b[i], mins, maxs, seen, stamp, stack, nums)
        if kind[i] == FAIL and try_jump[i] and _jump(H, head, a[i], b[i], mins, maxs, seen, stamp,
                                                     stack, nums):
            kind[i] = JUMP


def stand_points(hull: Hull, candidates: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(origins, ok): where a player stands on each candidate floor point, if anywhere."""
    t = _Tracer(hull)
    cand = np.ascontiguousarray(candidates, np.float64).reshape(-1, 3)
    out, ok = np.zeros_like(cand), np.zeros(len(cand), bool)
    _stand(t.args, t.head, cand, PLAYER_MINS, PLAYER_MAXS, t.seen, t.stamp, t.stack, t.nums,
           out, ok)
    return out, ok


def move_kinds(hull: Hull, a: np.ndarray, b: np.ndarray, try_jump: np.ndarray | None = None
               ) -> np.ndarray:
    """Kind code (``KINDS``) of the move from each origin a to b, ``FAIL`` when none works."""
    t = _Tracer(hull)
    a = np.ascontiguousarray(a, np.float64).reshape(-1, 3)
    b = np.ascontiguousarray(b, np.float64).reshape(-1, 3)
    jump = np.ones(len(a), bool) if try_jump is None else np.ascontiguousarray(try_jump, bool)
    kind = np.zeros(len(a), np.int8)
    _moves(t.args, t.head, a, b, jump, PLAYER_MINS, PLAYER_MAXS, t.seen, t.stamp, t.stack,
           t.nums, kind)
    return kind
