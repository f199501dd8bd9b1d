"""The hybrid states of a planet robot (Fig. 3 of the paper, Algorithm 1)."""

from __future__ import annotations

from enum import IntEnum


class Mode(IntEnum):
    """Hybrid state of a planet robot: States 1-4 of Fig. 3, ``STOPPED`` (the failure mode of
    Algorithm 1) and ``HERD`` (being led to the next packing)."""

    STOPPED = 0
    DEPLOY = 1
    TO_PIVOT = 2
    TRACK_PACKING = 3
    TRACK_SPILL = 4
    HERD = 5  # following the pivot to the next packing (Sec. II-D); not a coverage state


CLEANING_MODES = (Mode.TRACK_PACKING, Mode.TRACK_SPILL)
