"""Pose differences between capture poses, computed once and kept.

:class:`CaptureEstimates` holds, for one capture grid (:mod:`core.views.capture`), each
panorama's features (:func:`~core.views.posediff.extract_features`, computed on first use)
and each ordered pair's pose difference (:func:`~core.views.posediff.pose_difference`,
likewise), so that the views ahead of the layout (:mod:`core.views.ahead`) and a cache of
estimates filled afterwards share them instead of computing them twice.
"""

from __future__ import annotations

from core.views.capture import CaptureSet
from core.views.posediff import PanoramaFeatures, PoseDiff, extract_features, pose_difference

__all__ = ["CaptureEstimates"]


class CaptureEstimates:
    """Pose differences between capture poses, each pair and each panorama's features
    computed once: the views ahead of the layout and the cache of estimates share them.

    ``estimates(s, v)`` is the pose difference of the panorama at capture pose ``v`` seen
    from capture pose ``s`` (:func:`~core.views.posediff.pose_difference`).

    Args:
        capture: the capture grid whose panoramas are compared (kept, not copied).
    """

    def __init__(self, capture: CaptureSet) -> None:
        self.capture = capture
        self._features: dict[int, PanoramaFeatures] = {}  # capture index -> features
        self._pairs: dict[tuple[int, int], PoseDiff] = {}  # (s, v) -> pose difference

    def features(self, i: int) -> PanoramaFeatures:
        """The features of capture pose ``i``'s panorama."""
        if i not in self._features:
            self._features[i] = extract_features(self.capture.panoramas[i])
        return self._features[i]

    def __call__(self, s: int, v: int) -> PoseDiff:
        key = (int(s), int(v))
        if key not in self._pairs:
            self._pairs[key] = pose_difference(self.features(key[1]), self.features(key[0]))
        return self._pairs[key]
