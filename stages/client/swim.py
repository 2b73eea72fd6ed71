"""Swimming up: what a player holds where pmove swims it rather than walks it.

pmove swims a player whose waist is under water (``waterlevel`` 2 or more: the point 1 qu
below its origin is in a liquid, yquake2 ``PM_CatagorizePosition``): it sinks unless up is
held, and a jump press lifts it at 100 qu/s only while held (``PM_CheckJump``), so a
player who means to get out holds up until its head is out and its moves carry it over the
edge (``PM_CheckSpecialMovement``'s water jump). A player standing on a pool's floor or on
an underwater step is on the ground all the same, so "off the ground a second"
(``humanlike.SWIM_FRAMES``) never told the task bots they were in water: on urbanjungle's
pool at (272, 1952), whose steps out rise 32 and 54 qu with the surface at z -828, a bot
stood on the first step with its head under, pressing into the second, for 10-30 s of a
run, and drowned in one (arena version 7, Shotgun from spawn 1).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

SWIM_UP = 200.0  # usercmd upmove held while swimming up (>= 10: pmove's jump held)
ABOVE_QU = 16.0  # the point it heads for lies this far above the origin: swim up to it


def in_water(hull) -> Callable[[np.ndarray], bool]:
    """Whether a player at an origin swims there: the point 1 qu below it in a liquid of
    the map's ``hull`` (``stages.maps.hull.Hull``; water, slime or lava)."""
    from ..maps.collision import point_leaf
    from ..maps.formats import MASK_WATER

    def wet(origin: np.ndarray) -> bool:
        p = np.asarray(origin, float) - [0.0, 0.0, 1.0]
        return bool(hull.leaf_contents[point_leaf(hull, p)[0]] & MASK_WATER)

    return wet


def swim_up(cmd, origin: np.ndarray, aim: np.ndarray | None,
            liquid: Callable[[np.ndarray], bool] | None) -> bool:
    """Hold up in ``cmd`` when ``liquid`` says the player at ``origin`` swims and ``aim``
    (where it heads) lies more than ``ABOVE_QU`` above it; True when it did."""
    if liquid is None or aim is None or float(aim[2] - origin[2]) <= ABOVE_QU:
        return False
    if not liquid(origin):
        return False
    cmd.up = max(float(cmd.up), SWIM_UP)
    return True
