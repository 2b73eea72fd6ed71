"""A map's collision lumps as flat arrays (:class:`Hull`), checked so compiled traces may
follow every index without a bounds check.

``load_hull`` reads the world model's (or a submodel's) planes, nodes, leafs, leaf brushes,
brushes and brush sides, refusing with a :class:`MapError` at the record's byte any index
outside its lump and any child stored before its parent node (qbsp writes parents first, so
no walk of the tree can loop). ``with_models`` adds solid brush entities at their spawn
origins, ``with_boxes`` solid axis-aligned boxes (SOLID_BBOX entities) in place of any it had,
each kept as the six planes of the box-shaped hull the engine clips such an entity through
(CM_HeadnodeForBox); ``without_boxes`` drops them.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from .bsp import Bsp
from .formats import Lump


@dataclass(frozen=True)
class Hull:
    """The collision lumps of one map as flat arrays (indices checked by :func:`load_hull`)."""

    plane_normal: np.ndarray   # (P, 3) float64
    plane_dist: np.ndarray     # (P,) float64
    plane_type: np.ndarray     # (P,) int32: 0-2 axial (x, y, z), else any
    node_plane: np.ndarray     # (N,) int32
    node_children: np.ndarray  # (N, 2) int32: >= 0 a node, < 0 the leaf -1 - c
    leaf_contents: np.ndarray  # (L,) int32
    leaf_cluster: np.ndarray   # (L,) int32: -1 outside the playable space (or solid)
    leaf_area: np.ndarray      # (L,) int32
    leaf_first: np.ndarray     # (L,) int32 into leafbrushes
    leaf_count: np.ndarray     # (L,) int32
    leafbrushes: np.ndarray    # (LB,) int32 brush indices
    brush_first: np.ndarray    # (B,) int32 into side_plane
    brush_count: np.ndarray    # (B,) int32
    brush_contents: np.ndarray  # (B,) int32
    side_plane: np.ndarray     # (S,) int32
    headnode: int = 0          # of the world model
    mins: tuple = (-4096.0,) * 3  # the model's bounds
    maxs: tuple = (4096.0,) * 3
    # solid brush entities (doors, walls: the BSP's submodels) traced with the world, each
    # moved by its origin as the game places it at spawn (see :func:`with_models`)
    sub_head: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int32))
    sub_origin: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    sub_lo: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # world bounds
    sub_hi: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    # solid point entities' boxes (SOLID_BBOX: the teleporter pads of deathmatch spawns)
    box_lo: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    box_hi: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    # and their sides as planes, six a box (+x, -x, +y, -y, +z, -z; see :func:`box_planes`)
    box_normal: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    box_dist: np.ndarray = field(default_factory=lambda: np.zeros(0))
    box_side: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int32))

    def kernel_args(self) -> tuple:
        """The arrays in the order :func:`stages.maps.tracekernels.trace_all` takes them
        (after ``head``); every caller unpacks this tuple, none indexes it."""
        return (self.plane_normal, self.plane_dist, self.plane_type, self.node_plane,
                self.node_children, self.leaf_contents, self.leaf_first, self.leaf_count,
                self.leafbrushes, self.brush_first, self.brush_count, self.brush_contents,
                self.side_plane, self.sub_head, self.sub_origin, self.sub_lo, self.sub_hi,
                self.box_lo, self.box_hi, self.box_normal, self.box_dist, self.box_side)


def _check(bsp: Bsp, lump: Lump, index: np.ndarray, bad: np.ndarray, what: str) -> None:
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise bsp.error(bsp.offset_of(lump, i), f"{lump.name} record {i}: {what} out of range "
                                                 f"({int(index[i])})")


def load_hull(bsp: Bsp, model: int = 0) -> Hull:
    """The collision arrays of ``bsp`` for brush model ``model`` (0: the world).

    Raises :class:`MapError` (at the record's byte) on any index the traces would follow
    outside its lump, and on a child stored before its parent node.
    """
    planes, nodes, leafs = (bsp.records(x) for x in (Lump.PLANES, Lump.NODES, Lump.LEAFS))
    lb, brushes, sides = (bsp.records(x) for x in (Lump.LEAFBRUSHES, Lump.BRUSHES, Lump.BRUSHSIDES))
    models = bsp.records(Lump.MODELS)
    if model >= len(models) or not len(nodes) or not len(leafs) or not len(planes):
        raise bsp.error(bsp.lumps[Lump.NODES][0], "map has no BSP tree (nodes, leafs, planes)")
    head = int(models[model]["headnode"])
    if not 0 <= head < len(nodes):
        raise bsp.error(bsp.offset_of(Lump.MODELS, model), f"headnode {head} out of range")
    children = nodes["children"].astype(np.int32)
    idx = np.arange(len(nodes))[:, None]
    _check(bsp, Lump.NODES, nodes["planenum"], (nodes["planenum"] < 0)
           | (nodes["planenum"] >= len(planes)), "plane")
    bad = np.where(children >= 0, (children <= idx) | (children >= len(nodes)),
                   -1 - children >= len(leafs)).any(axis=1)
    _check(bsp, Lump.NODES, children.max(axis=1), bad, "child (or one stored before its parent)")
    first = leafs["firstleafbrush"].astype(np.int64)
    count = leafs["numleafbrushes"].astype(np.int64)
    _check(bsp, Lump.LEAFS, first, first + count > len(lb), "leaf brushes")
    _check(bsp, Lump.LEAFBRUSHES, lb, lb >= len(brushes), "brush")
    bfirst, bcount = brushes["firstside"].astype(np.int64), brushes["numsides"].astype(np.int64)
    _check(bsp, Lump.BRUSHES, bfirst, (bfirst < 0) | (bcount < 0) | (bfirst + bcount > len(sides)),
           "brush sides")
    _check(bsp, Lump.BRUSHSIDES, sides["planenum"], sides["planenum"] >= len(planes), "plane")
    i32 = np.int32
    # an axial plane's type is its axis, an index the kernels read without a bounds check:
    # any other value (3-5 in real maps, anything in a damaged one) is a general plane
    ptype = planes["type"].astype(np.int64)
    ptype = np.where((ptype >= 0) & (ptype < 3), ptype, 3).astype(i32)
    return Hull(planes["normal"].astype(np.float64), planes["dist"].astype(np.float64),
                ptype, nodes["planenum"].astype(i32),
                np.ascontiguousarray(children), leafs["contents"].astype(i32),
                leafs["cluster"].astype(i32), leafs["area"].astype(i32), first.astype(i32),
                count.astype(i32), lb.astype(i32), bfirst.astype(i32), bcount.astype(i32),
                brushes["contents"].astype(i32), sides["planenum"].astype(i32), head,
                tuple(float(v) for v in models[model]["mins"]),
                tuple(float(v) for v in models[model]["maxs"]))


def box_planes(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(normals (6m, 3), dists (6m,)) of the boxes ``lo``..``hi``: for each box its sides
    +x at hi, -x at lo, +y, -y, +z, -z, the order the traces try them in."""
    lo, hi = np.asarray(lo, np.float64).reshape(-1, 3), np.asarray(hi, np.float64).reshape(-1, 3)
    normal = np.zeros((len(lo), 6, 3))
    dist = np.zeros((len(lo), 6))
    for j in range(3):
        normal[:, 2 * j, j], normal[:, 2 * j + 1, j] = 1.0, -1.0
        dist[:, 2 * j], dist[:, 2 * j + 1] = hi[:, j], -lo[:, j]
    return normal.reshape(-1, 3), dist.reshape(-1)


def with_boxes(hull: Hull, lo: np.ndarray, hi: np.ndarray) -> Hull:
    """``hull`` with solid axis-aligned boxes ``lo``..``hi`` ((m, 3) world bounds) in place of
    its boxes (it does not add to them)."""
    lo, hi = np.asarray(lo, np.float64).reshape(-1, 3), np.asarray(hi, np.float64).reshape(-1, 3)
    normal, dist = box_planes(lo, hi)
    return replace(hull, box_lo=lo, box_hi=hi, box_normal=normal, box_dist=dist,
                   box_side=np.arange(len(dist), dtype=np.int32))


def without_boxes(hull: Hull) -> Hull:
    """``hull`` with no solid boxes (its brushes and brush models kept)."""
    return with_boxes(hull, np.zeros((0, 3)), np.zeros((0, 3)))


def with_models(hull: Hull, bsp: Bsp, models: np.ndarray, origins: np.ndarray) -> Hull:
    """``hull`` with brush models ``models`` (indices into the models lump, > 0) solid at
    ``origins``, as the server clips a move against the world and then each solid entity
    (SV_ClipMoveToEntities; angles are left out: every door here starts closed, unturned)."""
    recs = bsp.records(Lump.MODELS)
    models = np.asarray(models, np.int64).reshape(-1)
    bad = (models <= 0) | (models >= len(recs))
    if bad.any():
        raise bsp.error(bsp.lumps[Lump.MODELS][0], f"no brush model {int(models[bad][0])}")
    head = recs["headnode"][models].astype(np.int64)
    if ((head < 0) | (head >= len(hull.node_plane))).any():
        i = int(models[(head < 0) | (head >= len(hull.node_plane))][0])
        raise bsp.error(bsp.offset_of(Lump.MODELS, i), f"headnode of model {i} out of range")
    org = np.asarray(origins, np.float64).reshape(-1, 3)
    return replace(hull, sub_head=head.astype(np.int32), sub_origin=org,
                   sub_lo=recs["mins"][models].astype(np.float64) + org,
                   sub_hi=recs["maxs"][models].astype(np.float64) + org)

