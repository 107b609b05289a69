"""Pose differences between capture poses, computed once and kept.

:class:`CaptureEstimates` holds, for one capture grid (:mod:`core.views.capture`), each
panorama's features (:func:`~core.views.posediff.extract_features`, computed on first use)
and each ordered pair's pose difference (:func:`~core.views.posediff.pose_difference`,
likewise), so that the views ahead of the layout (:mod:`core.views.ahead`) and a cache of
estimates filled afterwards share them instead of computing them twice.
:class:`CachedEstimates` reads them through a :class:`~core.views.cache.PoseDiffCache` (kept
in a file or the database between runs), and :func:`compute_estimates` fills that cache for
many pairs at once with worker processes.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
import sys
from collections import deque
from collections.abc import Iterator, Sequence
from concurrent.futures import Future, ProcessPoolExecutor
from itertools import islice

from core.views.cache import PoseDiffCache
from core.views.capture import CaptureSet
from core.views.posediff import PanoramaFeatures, PoseDiff, extract_features, pose_difference

__all__ = ["CachedEstimates", "CaptureEstimates", "compute_estimates"]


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


class CachedEstimates:
    """:class:`CaptureEstimates` read through a cache: ``(s, v)`` (capture indices) from
    ``cache`` when it holds them, else computed and put there.

    Attributes:
        computed: how many estimates were computed (not read back).
    """

    def __init__(self, estimates: CaptureEstimates, cache: PoseDiffCache) -> None:
        self.estimates = estimates
        self.cache = cache
        self.computed = 0

    def __call__(self, s: int, v: int) -> PoseDiff:
        found = self.cache.get(s, v)
        if found is None:
            found = self.estimates(s, v)
            self.cache.put(s, v, found)
            self.computed += 1
        return found


_WORKER: dict[str, CaptureEstimates] = {}
"""In a worker process of :func:`compute_estimates`: the capture grid's estimates."""

WORKER_CHUNK = 8
"""Current poses per task of a worker: each worker extracts the features of a current pose
once (and of every stored view once)."""

MIN_PARALLEL = 1000
"""Fewer missing pairs than this are computed in the calling process: a worker takes some
seconds to start."""


def _setup_worker(capture: CaptureSet) -> None:
    # Ctrl-C reaches the whole process group: the caller stops the pool, a worker just ends.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if hasattr(signal, "pthread_sigmask"):  # blocked by the caller's _interrupts_held
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGTERM})  # the pool's terminate
    _WORKER["estimates"] = CaptureEstimates(capture)


def _estimate_pairs(pairs: list[tuple[int, int]]) -> list[PoseDiff]:
    estimates = _WORKER["estimates"]
    return [estimates(s, v) for s, v in pairs]


@contextlib.contextmanager
def _one_blas_thread() -> Iterator[None]:
    """``OMP_NUM_THREADS=1`` for the processes started inside (unless it is set): two
    workers on two cores with two BLAS threads each run many times slower."""
    before = os.environ.get("OMP_NUM_THREADS")
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    try:
        yield
    finally:
        if before is None:
            os.environ.pop("OMP_NUM_THREADS", None)


@contextlib.contextmanager
def _interrupts_held() -> Iterator[None]:
    """SIGINT and SIGTERM held back in this thread while inside (delivered on leaving) and
    blocked in the processes started inside (a worker unblocks SIGTERM once it has started,
    :func:`_setup_worker`). Starting a worker writes the capture grid down a pipe while the
    worker starts up (seconds); Ctrl-C, or a SIGTERM that ``pavlov`` turns into an
    exception, in the middle would leave the worker a truncated start and a traceback
    (seen with SIGTERM on a busy machine: ``pickle data was truncated``)."""
    if not hasattr(signal, "pthread_sigmask"):
        yield
        return
    before = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, before)


def compute_estimates(
    estimates: CachedEstimates,
    pairs: Sequence[tuple[int, int]],
    workers: int,
    *,
    min_parallel: int = MIN_PARALLEL,
    log: bool = True,
) -> int:
    """Put the pose difference of every pair ``(s, v)`` of capture indices that the cache
    lacks into it, computed by ``workers`` processes (here when ``workers`` is 1 or fewer
    than ``min_parallel`` are missing). The processes are spawned, not forked (the caller
    may run threads), and each receives the capture grid once (about 28 MB of panoramas on
    the built-in map). The estimates are the same whatever ``workers``.

    Args:
        estimates: the cache and the capture grid's estimates.
        pairs: ``(current pose, stored view's pose)`` capture indices; repeats are computed
            once.
        workers: processes.
        min_parallel: see above.
        log: progress every 5,000 estimates to stderr.

    Returns:
        How many were computed.
    """
    missing = list(dict.fromkeys((int(s), int(v)) for s, v in pairs
                                 if estimates.cache.get(s, v) is None))  # fmt: skip
    if workers <= 1 or len(missing) < min_parallel:
        for s, v in missing:
            estimates(s, v)
        return len(missing)
    by_pose: dict[int, list[tuple[int, int]]] = {}
    for s, v in missing:
        by_pose.setdefault(s, []).append((s, v))
    poses = sorted(by_pose)
    chunks = [[p for s in poses[k : k + WORKER_CHUNK] for p in by_pose[s]]
              for k in range(0, len(poses), WORKER_CHUNK)]  # fmt: skip
    done = 0
    queue = iter(chunks)
    inflight: deque[tuple[list[tuple[int, int]], Future[list[PoseDiff]]]] = deque()
    spawn = multiprocessing.get_context("spawn")
    with _one_blas_thread(), ProcessPoolExecutor(
        workers, mp_context=spawn, initializer=_setup_worker,
        initargs=(estimates.estimates.capture,),
    ) as pool:  # fmt: skip
        # At most two chunks per worker in flight, so that leaving early (an interrupt, or
        # the interpreter exiting, which waits for submitted work) waits a few seconds. The
        # first submits start the workers.
        with _interrupts_held():
            for chunk in islice(queue, 2 * workers):
                inflight.append((chunk, pool.submit(_estimate_pairs, chunk)))
        while inflight:
            chunk, found = inflight.popleft()
            for (s, v), estimate in zip(chunk, found.result(), strict=True):
                estimates.cache.put(s, v, estimate)
            done += len(chunk)
            for nxt in islice(queue, 1):
                inflight.append((nxt, pool.submit(_estimate_pairs, nxt)))
            if log and done // 5000 > (done - len(chunk)) // 5000:
                print(f"[estimates] {done}/{len(missing)} pose differences computed "
                      f"({workers} workers)", file=sys.stderr, flush=True)  # fmt: skip
    estimates.computed += done
    return done
