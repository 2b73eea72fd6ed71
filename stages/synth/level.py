"""The synthetic map ``synth1``: rooms, corridors and ramps on two floors, items at fixed spots.

Geometry is only what the scripted players need: convex rooms (a player may
walk straight between any two points of one room), corridors and ramps as
polylines between room doors, and a shortest-path planner over the door graph.
Floors are at z = 0 and z = 256; a standing player's origin is 24 qu above
the floor, as in baseq2 (player bbox -24 .. +32).

Everything here is a constant of the map, so every demo of a corpus shares it
(leave-one-demo-out downstream needs one map).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse.csgraph import shortest_path

MAP_NAME = "synth1"
MAP_TITLE = "Synthetic Arena"
VIEW_HEIGHT = 24.0  # player origin above the floor
ROUTE_SLACK = 1.6   # routes up to 1.6 x the shortest are habits' alternatives


@dataclass(frozen=True)
class Room:
    name: str
    center: tuple[float, float]
    half: tuple[float, float]
    floor: float

    def contains(self, p, margin: float = 0.0) -> bool:
        return (abs(p[0] - self.center[0]) <= self.half[0] - margin
                and abs(p[1] - self.center[1]) <= self.half[1] - margin
                and abs(p[2] - self.floor) < 64)


ROOMS: tuple[Room, ...] = (
    Room("atrium", (0.0, 0.0), (320.0, 320.0), 0.0),
    Room("west", (-1152.0, 0.0), (256.0, 256.0), 0.0),
    Room("east", (1152.0, 0.0), (256.0, 256.0), 0.0),
    Room("south", (0.0, -1152.0), (288.0, 256.0), 0.0),
    Room("north", (0.0, 1280.0), (320.0, 256.0), 256.0),
    Room("upper_east", (1152.0, 1280.0), (256.0, 256.0), 256.0),
)
ROOM_INDEX = {r.name: i for i, r in enumerate(ROOMS)}

#: corridors and ramps: (room a, room b, polyline from a's door to b's door, floor z per point)
CORRIDORS: tuple[tuple[str, str, tuple[tuple[float, float, float], ...]], ...] = (
    ("atrium", "west", ((-320, 0, 0), (-896, 0, 0))),
    ("atrium", "east", ((320, 64, 0), (896, 64, 0))),
    ("atrium", "south", ((0, -320, 0), (0, -896, 0))),
    ("west", "south", ((-1152, -256, 0), (-1152, -1152, 0), (-288, -1152, 0))),
    ("atrium", "north", ((0, 320, 0), (0, 512, 0), (0, 1024, 256))),  # ramp, 27 degrees
    ("north", "upper_east", ((320, 1280, 256), (896, 1280, 256))),
    ("upper_east", "east", ((1152, 1024, 256), (1152, 768, 256), (1152, 256, 0))),  # ramp
)


@dataclass(frozen=True)
class ItemSpot:
    """An item placed on the map; ``item`` names the baseq2 item (CS_ITEMS entry)."""

    item: str
    pos: tuple[float, float, float]  # floor point


ITEM_SPOTS: tuple[ItemSpot, ...] = (
    ItemSpot("Railgun", (-1280, 96, 0)),
    ItemSpot("Slugs", (-1040, -160, 0)),
    ItemSpot("Rocket Launcher", (1280, -96, 0)),
    ItemSpot("Rockets", (1040, 160, 0)),
    ItemSpot("Combat Armor", (0, -1300, 0)),
    ItemSpot("Jacket Armor", (-200, -1250, 0)),
    ItemSpot("Health", (200, -1050, 0)),
    ItemSpot("Health", (200, 200, 0)),
    ItemSpot("Health", (-200, -200, 0)),
    ItemSpot("Armor Shard", (-200, 200, 0)),
    ItemSpot("Armor Shard", (200, -200, 0)),
    ItemSpot("Mega Health", (0, 1440, 256)),
    ItemSpot("Shells", (-200, 1200, 256)),
    ItemSpot("Body Armor", (1250, 1400, 256)),
    ItemSpot("Super Shotgun", (1050, 1150, 256)),
)

#: deathmatch spawn points (floor point, yaw in degrees)
SPAWNS: tuple[tuple[tuple[float, float, float], float], ...] = (
    ((-1152, -150, 0), 90.0),
    ((1152, 150, 0), -90.0),
    ((150, -1200, 0), 180.0),
    ((1100, 1350, 256), -135.0),
    ((-150, 1350, 256), 0.0),
)


def room_of(p) -> int:
    """Index of the room holding floor point ``p`` (-1 when in a corridor)."""
    for i, r in enumerate(ROOMS):
        if r.contains(p):
            return i
    return -1


class NavGraph:
    """Shortest walking paths between points in rooms, through corridor doors.

    Nodes are the corridor end points (doors); two doors of one room are
    joined straight, and each corridor joins its two doors along its polyline.
    """

    def __init__(self) -> None:
        doors, door_room, edges = [], [], []
        self.corridor_of: dict[tuple[int, int], tuple[np.ndarray, ...]] = {}
        for a, b, pts in CORRIDORS:
            pts = np.asarray(pts, float)
            ia, ib = len(doors), len(doors) + 1
            doors += [pts[0], pts[-1]]
            door_room += [ROOM_INDEX[a], ROOM_INDEX[b]]
            length = np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()
            edges.append((ia, ib, length))
            self.corridor_of[(ia, ib)] = pts
            self.corridor_of[(ib, ia)] = pts[::-1]
        self.doors = np.asarray(doors)
        self.door_room = np.asarray(door_room)
        n = len(doors)
        w = np.full((n, n), np.inf)
        for i in range(n):
            for j in range(n):
                if i != j and self.door_room[i] == self.door_room[j]:
                    w[i, j] = np.linalg.norm(self.doors[i] - self.doors[j])
        for i, j, length in edges:
            w[i, j] = w[j, i] = length
        w[~np.isfinite(w)] = 0  # csgraph: 0 = no edge
        self.dist, self.pred = shortest_path(w, directed=False, return_predecessors=True)

    def routes(self, start, goal, slack: float = ROUTE_SLACK) -> list[tuple[int, int]]:
        """(start door, goal door) pairs, cheapest first, whose route is at most ``slack``
        times the shortest: the alternatives a player's habit chooses between."""
        start, goal = np.asarray(start, float), np.asarray(goal, float)
        da = np.flatnonzero(self.door_room == room_of(start))
        db = np.flatnonzero(self.door_room == room_of(goal))
        cost = (np.linalg.norm(self.doors[da] - start, axis=1)[:, None] + self.dist[np.ix_(da, db)]
                + np.linalg.norm(self.doors[db] - goal, axis=1)[None, :])
        order = np.argsort(cost, axis=None, kind="stable")
        best = cost.flat[order[0]]
        return [(int(da[k // len(db)]), int(db[k % len(db)])) for k in order
                if cost.flat[k] <= slack * best]

    def path(self, start, goal, doors: tuple[int, int] | None = None) -> np.ndarray:
        """Floor-point polyline from ``start`` to ``goal`` (both inside rooms), through the
        given (start door, goal door) pair, else the shortest."""
        start, goal = np.asarray(start, float), np.asarray(goal, float)
        ra, rb = room_of(start), room_of(goal)
        if ra < 0 or rb < 0:
            raise ValueError("path ends must be inside rooms")
        if ra == rb:
            return np.stack([start, goal])
        first, last = doors if doors is not None else self.routes(start, goal, 1.0)[0]
        da, db, i, j = np.array([first]), np.array([last]), 0, 0
        chain = [db[j]]
        while chain[-1] != da[i]:
            chain.append(self.pred[da[i], chain[-1]])
        chain = chain[::-1]
        pts = [start]
        for u, v in zip(chain[:-1], chain[1:]):
            pts.extend(self.corridor_of[(u, v)] if (u, v) in self.corridor_of
                       else [self.doors[u], self.doors[v]])
        pts.append(goal)
        out = np.asarray(pts, float)
        keep = np.r_[True, np.linalg.norm(np.diff(out, axis=0), axis=1) > 1e-6]
        return out[keep]

    def distance(self, start, goal) -> float:
        p = self.path(start, goal)
        return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())


def round_corners(poly: np.ndarray, radius: float = 40.0, passes: int = 2) -> np.ndarray:
    """Cut each interior corner at most ``radius`` back along both legs (Chaikin, bounded).

    Humans do not walk to a corner and pivot; a bounded cut keeps the path
    inside 128-wide corridors while making turns gradual.
    """
    for _ in range(passes):
        if len(poly) < 3:
            return poly
        out = [poly[0]]
        for prev, cur, nxt in zip(poly[:-2], poly[1:-1], poly[2:]):
            a, b = prev - cur, nxt - cur
            la, lb = np.linalg.norm(a), np.linalg.norm(b)
            out.append(cur + a / la * min(radius, 0.25 * la))
            out.append(cur + b / lb * min(radius, 0.25 * lb))
        out.append(poly[-1])
        poly = np.asarray(out)
        radius *= 0.5
    return poly
