"""Routes with a life's failed moves priced out once, not again for every route.

``Navigator.route`` prices each failed move (``FAILED_EDGE_COST``) in a Python loop on a
fresh copy of the graph, every route. The task bots' list starts with the moves a client
cannot make (``arena_paper.unmakeable``: 3,951 of urbanjungle's 107,183 edges) and grows
with the map's runs, so each route a task bot planned took 21 ms (96% of it that loop),
and a bot starts one at every climb, rejoin and re-route. At the arena's timescale 10 a
server frame is 10 ms of wall clock: while the client planned, the server ran 2-6 frames
with no command from it, then the client answered the queued frames with commands made
for where it had stood, which the server ran one after another. In a run of urbanjungle
with the version-7 bot, ``own_spots`` and the swim rule, 4 of the 5 failed runs fell into
the railgun pool (surface 56 qu below its rim: no way out), each so: a route started by the
ramp to the railgun, 4-6 frames with the player standing still, then 100-200 qu run blind
over the platform's north edge; its frames held 118 one-frame moves over 80 qu (pmove runs
30 qu a frame), the next run's with this class 11.

:class:`PricedNavigator` keeps the graph with the failed moves priced as the list grows
(vectorized over the edges), and routes on it as ``Navigator.route`` would with that list.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .navigate import FAILED_EDGE_COST, Navigator, Route


class PricedNavigator(Navigator):
    """A :class:`Navigator` (sharing its arrays) whose ``route`` prices ``avoid_edges`` into
    a kept graph: only the moves appended since the last route, all of them for a new list."""

    def __init__(self, nav: Navigator) -> None:
        self.__dict__.update(nav.__dict__)  # xyz, kinds, tree: shared, read only
        self._base = nav._graph
        n = self._base.shape[0]
        rows = np.repeat(np.arange(n, dtype=np.int64), np.diff(self._base.indptr))
        self._keys = rows * n + self._base.indices  # each stored edge as src * n + dst
        self._list: Sequence | None = None  # the list priced, and how much of it
        self._len = 0
        self._priced: set[tuple[int, int]] = set()
        self.priced_edges = 0  # pricings made (each move once per list)

    def _price(self, edges: Sequence[tuple[int, int]]) -> None:
        """Price the moves of ``edges`` not priced yet: the list the last route priced, grown
        by appends (as a leg driver's ``failed_edges``), costs its new moves alone; another
        list is priced afresh."""
        if edges is not self._list or len(edges) < self._len:
            self._graph, self._priced, self._list, self._len = self._base, set(), edges, 0
        new = {(int(u), int(v)) for u, v in edges[self._len:]} - self._priced
        self._len = len(edges)
        if not new:
            return
        n = self._base.shape[0]
        hit = np.isin(self._keys, np.array([u * n + v for u, v in new], np.int64))
        graph = self._graph.copy() if self._graph is self._base else self._graph
        graph.data[hit] *= FAILED_EDGE_COST
        self._graph, self._priced = graph, self._priced | new
        self.priced_edges += len(new)

    def route(self, start, goal, avoid: Sequence[int] = (),
              avoid_edges: Sequence[tuple[int, int]] = (), start_node: int | None = None
              ) -> Route | None:
        """``Navigator.route`` with ``avoid_edges`` priced into the kept graph."""
        self._price(avoid_edges)
        return super().route(start, goal, avoid, (), start_node)
