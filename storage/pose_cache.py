"""A :class:`core.views.cache.PoseDiffCache` kept in the database (table ``pose_estimates``).

The teaching experiment estimates the pose difference of every capture pose against every
stored view once; with ``pavlov experiment teach --db URL`` the estimates live in the
database under a key naming the capture set and the estimator, by pairs of capture poses, so
a later run (or another machine on the same database) does not redo the image matching.
All stored estimates are read when the cache opens; new ones are written by :meth:`flush`
in one transaction.
"""

from __future__ import annotations

from sqlalchemy.orm import Session, sessionmaker

from core.views.posediff import PoseDiff
from storage.db import transaction
from storage.repositories.estimates import add_pose_estimates, load_pose_estimates


class DatabasePoseDiffCache:
    """Pose-difference estimates of one capture set, from and to the database."""

    def __init__(self, sessions: sessionmaker[Session], map_id: int, cache_key: str) -> None:
        self.sessions = sessions
        self.map_id = map_id
        self.cache_key = cache_key
        with transaction(sessions) as session:
            self._stored = load_pose_estimates(session=session, map_id=map_id,
                                               cache_key=cache_key)  # fmt: skip
        self._new: dict[tuple[int, int], PoseDiff] = {}

    def get(self, capture: int, view: int) -> PoseDiff | None:
        key = (int(capture), int(view))
        return self._new.get(key) or self._stored.get(key)

    def put(self, capture: int, view: int, estimate: PoseDiff) -> None:
        key = (int(capture), int(view))
        if key in self._stored:
            raise ValueError(f"estimate {key} is already stored under {self.cache_key!r}")
        self._new[key] = estimate

    def __len__(self) -> int:
        return len(self._stored) + len(self._new)

    def flush(self) -> int:
        """Write the estimates added since the last flush; returns how many."""
        if not self._new:
            return 0
        with transaction(self.sessions) as session:
            n = add_pose_estimates(session=session, map_id=self.map_id,
                                   cache_key=self.cache_key, estimates=self._new)  # fmt: skip
        self._stored.update(self._new)
        self._new = {}
        return n
