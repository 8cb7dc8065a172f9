"""Bag analysis of exoskeleton runs: read with rosbags, compute metrics, plot, report.

ROS-free: nothing here imports rclpy. ``bag_reader`` turns a bag into the typed series
of ``series``; ``metrics`` gathers the typed results of the ``sections`` (one module per
section, figures on numpy arrays) under the thresholds of ``config``; ``plots`` draws
PNGs; ``report`` writes ``metrics.json`` and ``report.md``. The CLI is ``exo_control.analysis.cli``.
"""

from exo_control.analysis.bag_reader import (
    DEFAULT_TOPICS,
    TopicSpec,
    exo_typestore,
    find_msg_dirs,
    load_exo_bag,
    read_topics,
)
from exo_control.analysis.config import MetricsConfig
from exo_control.analysis.metrics import BagMetrics, compute_metrics
from exo_control.analysis.series import CANONICAL_JOINTS, ExoBagData

__all__ = [
    "CANONICAL_JOINTS",
    "DEFAULT_TOPICS",
    "BagMetrics",
    "ExoBagData",
    "MetricsConfig",
    "TopicSpec",
    "compute_metrics",
    "exo_typestore",
    "find_msg_dirs",
    "load_exo_bag",
    "read_topics",
]
