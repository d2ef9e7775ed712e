"""Region labels of a blade mesh, shared by every layer."""

from __future__ import annotations

from enum import IntEnum

import numpy as np


class Region(IntEnum):
    """Per-vertex region of a blade."""

    PLATFORM = 0
    SUCTION = 1
    PRESSURE = 2
    LEADING_EDGE = 3
    TRAILING_EDGE = 4
    TIP = 5


#: Short names used in files (case JSON, reports) for each region.
REGION_NAMES: dict[Region, str] = {
    Region.PLATFORM: "platform",
    Region.SUCTION: "SF",
    Region.PRESSURE: "PF",
    Region.LEADING_EDGE: "LE",
    Region.TRAILING_EDGE: "TE",
    Region.TIP: "tip",
}


def region_masks(labels: np.ndarray) -> dict[str, np.ndarray]:
    """Boolean masks by region name.

    Parameters
    ----------
    labels : (n,) int
        Per-vertex :class:`Region` values.

    Returns
    -------
    dict of str to (n,) bool
    """
    labels = np.asarray(labels)
    return {name: labels == int(region) for region, name in REGION_NAMES.items()}
