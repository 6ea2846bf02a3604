"""What the ingest stage saw in each topic: counts, rates, gaps, disorder, NaNs, corrupt frames.

One :class:`TopicReport` per mapped topic of a session, gathered in a :class:`SessionReport`;
:func:`combine_reports` makes the stage's metric file (numbers only, so ``dvc metrics show``
lists them) and :func:`report_frame` the table a notebook shows.

Header stamps of one topic are expected to increase in the bag's receive order. A stamp that
steps back is *out of order*; a stamp equal to an earlier one is a *duplicate*. The ingest stage
sorts the first kind (when the step is within a tolerance), drops the second, and counts both.

>>> order = order_stamps(np.array([10, 30, 20, 30, 40]))
>>> order.order.tolist(), order.keep.tolist(), order.out_of_order, order.duplicates
([0, 2, 1, 3, 4], [True, True, True, False, True], 1, 1)
>>> order.largest_backstep_ns, order.backstep_at_ns
(10, 20)
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from uavterrain.ingest.sessions import NS_PER_S

#: at most this many corrupt-frame stamps are listed per topic (all are counted)
MAX_LISTED_STAMPS = 100


@dataclass(frozen=True)
class StampOrder:
    """How to put one topic's messages in stamp order, and what was out of place."""

    order: np.ndarray          # (N,) stable permutation sorting the stamps
    keep: np.ndarray           # (N,) bool over the sorted messages: False for duplicates
    out_of_order: int          # messages stamped before an earlier-received one
    duplicates: int            # messages with the stamp of an earlier one
    largest_backstep_ns: int   # how far the worst one stepped back
    backstep_at_ns: int | None  # the worst one's stamp


def order_stamps(stamp_ns: np.ndarray) -> StampOrder:
    """Sort ``stamp_ns`` (int64, receive order) and find duplicates; see the module doc."""
    stamps = np.asarray(stamp_ns, dtype=np.int64)
    n = len(stamps)
    if n == 0:
        return StampOrder(np.zeros(0, np.int64), np.zeros(0, bool), 0, 0, 0, None)
    previous_max = np.maximum.accumulate(stamps)
    back = np.zeros(n, np.int64)
    back[1:] = previous_max[:-1] - stamps[1:]
    worst = int(np.argmax(back))
    order = np.argsort(stamps, kind="stable")
    ordered = stamps[order]
    keep = np.ones(n, bool)
    keep[1:] = ordered[1:] != ordered[:-1]
    return StampOrder(order, keep, int(np.count_nonzero(back > 0)), int(n - keep.sum()),
                      int(max(back[worst], 0)), int(stamps[worst]) if back[worst] > 0 else None)


def ns_to_s(ns: np.ndarray) -> np.ndarray:
    """int64 ns -> float64 s as ``sec + nanosec * 1e-9``, the float a header stamp reads as."""
    ns = np.asarray(ns, dtype=np.int64)
    sec, nanosec = np.divmod(ns, NS_PER_S)
    return sec.astype(np.float64) + nanosec.astype(np.float64) * 1e-9


@dataclass
class TopicReport:
    """One topic of one session, after sorting and dropping duplicates."""

    role: str
    topic: str
    msgtype: str
    present: bool = True
    messages: int = 0               # kept (after dropping duplicates)
    first_t: float | None = None    # s, header stamps
    last_t: float | None = None
    duration_s: float = 0.0
    median_dt_s: float | None = None
    rate_hz: float | None = None    # 1 / median dt
    max_dt_s: float | None = None   # the longest stamp interval
    gap_factor: float = 3.0
    gaps: int = 0                   # dt > gap_factor x median dt
    largest_gap_s: float = 0.0
    largest_gap_at_t: float | None = None  # stamp ending the largest gap
    out_of_order: int = 0           # sorted back into place (within tolerance)
    largest_backstep_s: float = 0.0
    duplicates: int = 0             # dropped
    nan_rows: int = 0               # rows with a NaN in a value column (kept)
    latency_median_s: float | None = None  # receive time - header stamp
    corrupt_frames: int = 0         # camera only: frames that do not decode (kept, ok=False)
    corrupt_stamps_ns: list[int] = field(default_factory=list)
    corrupt_reasons: list[str] = field(default_factory=list)


def topic_report(role: str, topic: str, msgtype: str, stamp_ns: np.ndarray,
                 receive_ns: np.ndarray, order: StampOrder, *, nan_rows: int = 0,
                 gap_factor: float = 3.0) -> TopicReport:
    """Statistics of one topic from its kept, sorted stamps (int64 ns)."""
    stamps = np.asarray(stamp_ns, dtype=np.int64)
    report = TopicReport(role, topic, msgtype, messages=len(stamps), gap_factor=gap_factor,
                         out_of_order=order.out_of_order, duplicates=order.duplicates,
                         largest_backstep_s=order.largest_backstep_ns / NS_PER_S,
                         nan_rows=int(nan_rows))
    if len(stamps) == 0:
        return report
    t = ns_to_s(stamps)
    report.first_t, report.last_t = float(t[0]), float(t[-1])
    report.duration_s = float((stamps[-1] - stamps[0]) / NS_PER_S)
    latency = (np.asarray(receive_ns, dtype=np.int64) - stamps) / NS_PER_S
    report.latency_median_s = float(np.median(latency))
    if len(stamps) > 1:
        dt = np.diff(stamps) / NS_PER_S
        median = float(np.median(dt))
        report.median_dt_s = median
        report.rate_hz = 1.0 / median if median > 0 else None
        report.max_dt_s = float(dt.max())
        big = dt > gap_factor * median
        report.gaps = int(np.count_nonzero(big))
        if report.gaps:
            worst = int(np.argmax(np.where(big, dt, -np.inf)))
            report.largest_gap_s, report.largest_gap_at_t = float(dt[worst]), float(t[worst + 1])
    return report


@dataclass
class SessionReport:
    """Everything ingest reports about one session."""

    session: str
    meta: dict[str, Any]            # session.yaml's session, terrain, site, robot, date
    bag: str                        # path relative to the raw folder
    bag_format: str                 # rosbag1 | rosbag2
    bag_bytes: int
    enu_origin: dict[str, Any] | None  # the origin NavSatFix fixes were converted about
    topics: list[TopicReport]
    unmapped_topics: dict[str, str]  # topic -> msgtype, in the bag but not in the map
    tables: dict[str, int]          # table name -> rows written
    #: the IMU's mount (rpy_deg, source) and gravity after it (direction, tilt_deg, samples)
    imu_mount: dict[str, Any] | None = None
    #: which source the later stages read: position (rtk_odometry | navsatfix |
    #: wheel_odometry_imu_heading) and odometry (wheel_odometry | position_track_imu_yaw_rate)
    motion_sources: dict[str, str] | None = None

    def topic(self, role: str) -> TopicReport:
        for report in self.topics:
            if report.role == role:
                return report
        raise KeyError(f"session {self.session} has no report for role {role!r}")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, doc: dict[str, Any]) -> SessionReport:
        topics = [TopicReport(**t) for t in doc["topics"]]
        return cls(**{**doc, "topics": topics})


#: the per-topic numbers the combined metric file keeps
METRIC_KEYS = ("messages", "rate_hz", "max_dt_s", "gaps", "largest_gap_s", "out_of_order",
               "duplicates", "nan_rows", "corrupt_frames", "latency_median_s", "duration_s")


def combine_reports(reports: Sequence[SessionReport]) -> dict[str, Any]:
    """The stage's metric document: per session and role, numbers only; plus totals."""
    sessions: dict[str, Any] = {}
    for report in reports:
        sessions[report.session] = {
            t.role: {k: getattr(t, k) for k in METRIC_KEYS if getattr(t, k) is not None}
            for t in report.topics if t.present}
    totals = {
        "sessions": len(reports),
        "messages": sum(t.messages for r in reports for t in r.topics),
        "gaps": sum(t.gaps for r in reports for t in r.topics),
        "out_of_order": sum(t.out_of_order for r in reports for t in r.topics),
        "duplicates": sum(t.duplicates for r in reports for t in r.topics),
        "nan_rows": sum(t.nan_rows for r in reports for t in r.topics),
        "corrupt_frames": sum(t.corrupt_frames for r in reports for t in r.topics),
    }
    return {"totals": totals, "sessions": sessions}


def report_frame(report: SessionReport) -> pd.DataFrame:
    """One row per role of a session: the report as a table (for notebooks)."""
    columns = ["role", "topic", "messages", "rate_hz", "max_dt_s", "gaps", "largest_gap_s",
               "out_of_order", "duplicates", "nan_rows", "corrupt_frames", "latency_median_s"]
    rows = [{k: getattr(t, k) for k in columns} for t in report.topics]
    return pd.DataFrame(rows, columns=columns).set_index("role")


def write_json_atomic(path: Path | str, doc: Any) -> Path:
    """Write ``doc`` as JSON through a temporary sibling renamed into place."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".partial", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as stream:
            json.dump(doc, stream, indent=2, allow_nan=False)
            stream.write("\n")
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def read_session_report(path: Path | str) -> SessionReport:
    """Read a ``data/interim/<session>/ingest_report.json``."""
    return SessionReport.from_dict(json.loads(Path(path).read_text(encoding="utf-8")))
