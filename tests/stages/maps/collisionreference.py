"""A slow, recursive box trace for expected values: one trace at a time in plain Python.

Written apart from ``stages.maps.collision`` (which walks the tree with an explicit
stack over arrays of traces): it follows the engine's recursive shape
(RecursiveHullCheck, TraceToLeaf, ClipBoxToBrush, BoxLeafnums, TestInLeaf) on the
hull's arrays, so a fuzzed disagreement points at one of the two.
"""

from __future__ import annotations

EPS = 0.03125


class RefTrace:
    def __init__(self, hull, start, end, mins, maxs, mask):
        self.h, self.mask = hull, mask
        self.start, self.end = [float(v) for v in start], [float(v) for v in end]
        self.mins, self.maxs = [float(v) for v in mins], [float(v) for v in maxs]
        self.fraction, self.normal, self.contents = 1.0, (0.0, 0.0, 0.0), 0
        self.startsolid = self.allsolid = False
        self.seen: set[int] = set()
        self.ispoint = all(v == 0 for v in self.mins + self.maxs)
        self.ext = [max(-a, b) for a, b in zip(self.mins, self.maxs)]
        if self.start == self.end:
            self._position()
        else:
            self._hull(hull.headnode, 0.0, 1.0, self.start, self.end)
        f = self.fraction
        self.endpos = self.end if f == 1.0 else [s + f * (e - s) for s, e in zip(self.start, self.end)]

    # -- helpers
    def _n(self, p):
        return [float(v) for v in self.h.plane_normal[p]]

    def _pushed(self, p):
        n = self._n(p)
        return n, float(self.h.plane_dist[p]) - sum(
            n[j] * (self.maxs[j] if n[j] < 0 else self.mins[j]) for j in range(3))

    def _brushes(self, leaf):
        h = self.h
        if not int(h.leaf_contents[leaf]) & self.mask:
            return []
        out = []
        for k in range(int(h.leaf_first[leaf]), int(h.leaf_first[leaf] + h.leaf_count[leaf])):
            b = int(h.leafbrushes[k])
            if b in self.seen:
                continue
            self.seen.add(b)
            if int(h.brush_contents[b]) & self.mask:
                out.append(b)
        return out

    def _sides(self, b):
        f = int(self.h.brush_first[b])
        return [int(self.h.side_plane[s]) for s in range(f, f + int(self.h.brush_count[b]))]

    # -- the sweep
    def _hull(self, num, f1, f2, a, z):
        if self.fraction <= f1:
            return
        if num < 0:
            for b in self._brushes(-1 - num):
                self._clip(b)
                if self.fraction == 0:
                    return
            return
        h = self.h
        p = int(h.node_plane[num])
        n, d = self._n(p), float(h.plane_dist[p])
        t1 = sum(n[j] * a[j] for j in range(3)) - d
        t2 = sum(n[j] * z[j] for j in range(3)) - d
        t = int(h.plane_type[p])
        if t < 3:
            t1, t2, off = a[t] - d, z[t] - d, self.ext[t]
        else:
            off = 0.0 if self.ispoint else sum(abs(self.ext[j] * n[j]) for j in range(3))
        c0, c1 = int(h.node_children[num, 0]), int(h.node_children[num, 1])
        if t1 >= off and t2 >= off:
            return self._hull(c0, f1, f2, a, z)
        if t1 < -off and t2 < -off:
            return self._hull(c1, f1, f2, a, z)
        if t1 < t2:
            side, fr2, fr = 1, (t1 + off + EPS) / (t1 - t2), (t1 - off + EPS) / (t1 - t2)
        elif t1 > t2:
            side, fr2, fr = 0, (t1 - off - EPS) / (t1 - t2), (t1 + off + EPS) / (t1 - t2)
        else:
            side, fr, fr2 = 0, 1.0, 0.0
        fr, fr2 = min(max(fr, 0.0), 1.0), min(max(fr2, 0.0), 1.0)
        mid = [a[j] + fr * (z[j] - a[j]) for j in range(3)]
        self._hull((c0, c1)[side], f1, f1 + (f2 - f1) * fr, a, mid)
        mid = [a[j] + fr2 * (z[j] - a[j]) for j in range(3)]
        self._hull((c0, c1)[side ^ 1], f1 + (f2 - f1) * fr2, f2, mid, z)

    def _clip(self, b):
        sides = self._sides(b)
        if not sides:
            return
        enter, leave, clip, getout, startout = -1.0, 1.0, None, False, False
        for p in sides:
            n, d = self._pushed(p) if not self.ispoint else (self._n(p), float(self.h.plane_dist[p]))
            d1 = sum(n[j] * self.start[j] for j in range(3)) - d
            d2 = sum(n[j] * self.end[j] for j in range(3)) - d
            getout |= d2 > 0
            startout |= d1 > 0
            if d1 > 0 and d2 >= d1:
                return
            if d1 <= 0 and d2 <= 0:
                continue
            if d1 > d2:
                f = (d1 - EPS) / (d1 - d2)
                if f > enter:
                    enter, clip = f, p
            else:
                leave = min(leave, (d1 + EPS) / (d1 - d2))
        if not startout:
            self.startsolid = True
            self.allsolid |= not getout
            return
        if enter < leave and -1 < enter < self.fraction:
            self.fraction = max(enter, 0.0)
            self.normal = tuple(self._n(clip))
            self.contents = int(self.h.brush_contents[b])

    # -- the position test
    def _position(self):
        lo = [self.start[j] + self.mins[j] - 1 for j in range(3)]
        hi = [self.start[j] + self.maxs[j] + 1 for j in range(3)]
        leafs: list[int] = []
        self._leafs(self.h.headnode, lo, hi, leafs)
        for leaf in leafs[:1024]:
            for b in self._brushes(leaf):
                inside = bool(self._sides(b))
                for p in self._sides(b):
                    n, d = self._pushed(p)
                    if sum(n[j] * self.start[j] for j in range(3)) - d > 0:
                        inside = False
                        break
                if inside:
                    self.fraction, self.startsolid, self.allsolid = 0.0, True, True
                    self.contents = int(self.h.brush_contents[b])
                    return

    def _leafs(self, num, lo, hi, out):
        if num < 0:
            out.append(-1 - num)
            return
        h = self.h
        p = int(h.node_plane[num])
        n, d = self._n(p), float(h.plane_dist[p])
        far = sum(n[j] * (hi[j] if n[j] >= 0 else lo[j]) for j in range(3))
        near = sum(n[j] * (lo[j] if n[j] >= 0 else hi[j]) for j in range(3))
        t = int(h.plane_type[p])
        if t < 3:
            far, near = (hi[t], lo[t])
            s = 1 if d <= lo[t] else 2 if d >= hi[t] else 3
        else:
            s = (1 if far >= d else 0) | (2 if near < d else 0)
        if s & 1:
            self._leafs(int(h.node_children[num, 0]), lo, hi, out)
        if s & 2:
            self._leafs(int(h.node_children[num, 1]), lo, hi, out)
