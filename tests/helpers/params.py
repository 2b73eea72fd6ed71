"""Every stage's default parameters, as the framework would give them."""

from __future__ import annotations

import stages

PARAMS = {s.name: s.params() for s in stages.STAGES}
