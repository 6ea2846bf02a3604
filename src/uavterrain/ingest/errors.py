"""The one error base of ``uavterrain.ingest``."""

from __future__ import annotations

from pathlib import Path


class IngestError(RuntimeError):
    """A session cannot be ingested; the message names the session, topic and stamp."""

    def __init__(self, message: str, *, session: str | None = None, topic: str | None = None,
                 stamp_ns: int | None = None, path: Path | str | None = None) -> None:
        self.session, self.topic, self.stamp_ns, self.path = session, topic, stamp_ns, path
        seconds, nanoseconds = divmod(stamp_ns, 1_000_000_000) if stamp_ns is not None else (0, 0)
        where = [f"session {session}" if session else "", f"topic {topic}" if topic else "",
                 f"t = {seconds}.{nanoseconds:09d} s" if stamp_ns is not None else "",
                 f"{path}" if path else ""]
        prefix = ", ".join(w for w in where if w)
        super().__init__(f"{prefix}: {message}" if prefix else message)
