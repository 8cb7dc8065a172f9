"""Footplates section: total force under each foot.

The total is the sum of the four force-sensing resistors of
``exo_msgs/FootplateReading`` (heel, lateral midfoot, first metatarsal, hallux), NaN
readings left out of the sum. Sides are reported in the order the bag reader found them.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from exo_control.analysis.sections.common import finite
from exo_control.analysis.series import FootplateSeries


@dataclass(frozen=True)
class FootplateFigures:
    """Total force of one footplate."""

    samples: int
    peak_total_force_n: float | None
    mean_total_force_n: float | None


def footplate_figures(series: FootplateSeries) -> FootplateFigures:
    """Peak and mean of the summed FSR forces of one footplate."""
    total = np.nansum(series.force_n, axis=1)
    return FootplateFigures(
        samples=int(total.shape[0]),
        peak_total_force_n=finite(np.max(total)) if total.size else None,
        mean_total_force_n=finite(np.mean(total)) if total.size else None,
    )


@dataclass(frozen=True)
class FootplatesSection:
    """The ``footplates`` section.

    Attributes:
        sides: Side (``left``/``right``) to its figures.
    """

    sides: dict[str, FootplateFigures]

    def to_dict(self) -> dict[str, Any]:
        """The ``footplates`` entry of ``metrics.json``: side to figures."""
        return {side: asdict(v) for side, v in self.sides.items()}


def footplates_section(footplates: Mapping[str, FootplateSeries]) -> FootplatesSection | None:
    """Figures of every footplate read, or None without any."""
    if not footplates:
        return None
    return FootplatesSection({side: footplate_figures(fp) for side, fp in footplates.items()})
