"""A cache of pose-difference estimates between capture poses and stored views.

Image matching is done once per pair of capture indices (the current pose, the stored
view's pose; :func:`core.views.estimates.compute_estimates` fills a cache); an experiment of
15,000 steps then only looks estimates up. :class:`PoseDiffCache` is the interface;
:class:`MemoryPoseDiffCache` is a dict that saves to and loads from an ``.npz`` file, and
``storage.pose_cache.DatabasePoseDiffCache`` keeps the estimates in the database.
"""

from __future__ import annotations

from pathlib import Path
from typing import Protocol

import numpy as np

from core.views.posediff import PoseDiff

__all__ = ["MemoryPoseDiffCache", "PoseDiffCache"]

_FIELDS = (
    "rotation",
    "direction",
    "matches",
    "inliers",
    "fraction",
    "parallax",
    "at_view",
    "feasible",
    "distance",
    "geometry",
)


class PoseDiffCache(Protocol):
    """Storage for estimates keyed by ``(capture index, view index)``."""

    def get(self, capture: int, view: int) -> PoseDiff | None:
        """The stored estimate, or None if it was never computed."""
        ...

    def put(self, capture: int, view: int, estimate: PoseDiff) -> None:
        """Store an estimate (replacing any earlier one)."""
        ...


class MemoryPoseDiffCache:
    """An in-memory :class:`PoseDiffCache`, saved as one ``.npz`` of columns."""

    def __init__(self) -> None:
        self._data: dict[tuple[int, int], PoseDiff] = {}

    def get(self, capture: int, view: int) -> PoseDiff | None:
        return self._data.get((int(capture), int(view)))

    def put(self, capture: int, view: int, estimate: PoseDiff) -> None:
        self._data[(int(capture), int(view))] = estimate

    def __len__(self) -> int:
        return len(self._data)

    def save(self, path: str | Path) -> None:
        """Write all entries to ``path`` (npz: keys (E, 2) int64 plus one column per field)."""
        keys = np.array(sorted(self._data), dtype=np.int64).reshape(-1, 2)
        cols = {
            f: np.array([getattr(self._data[tuple(k)], f) for k in keys.tolist()]) for f in _FIELDS
        }
        np.savez_compressed(path, keys=keys, **cols)

    @classmethod
    def load(cls, path: str | Path) -> MemoryPoseDiffCache:
        """Read a cache written by :meth:`save`."""
        cache = cls()
        with np.load(path) as data:
            keys = data["keys"]
            cols = {f: data[f] for f in _FIELDS if f in data.files}
        for e, (c, v) in enumerate(keys.tolist()):
            cache._data[(c, v)] = PoseDiff(
                rotation=float(cols["rotation"][e]),
                direction=float(cols["direction"][e]),
                matches=int(cols["matches"][e]),
                inliers=int(cols["inliers"][e]),
                fraction=float(cols["fraction"][e]),
                parallax=float(cols["parallax"][e]),
                at_view=bool(cols["at_view"][e]),
                feasible=bool(cols["feasible"][e]),
                distance=float(cols["distance"][e]) if "distance" in cols else float("nan"),
                geometry=float(cols["geometry"][e]) if "geometry" in cols else 0.0,
            )
        return cache
