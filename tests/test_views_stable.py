"""The pose difference gives the same estimates whichever loops NumPy and whichever kernels
OpenBLAS picked for the CPU."""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys

import numpy as np
import pytest

from core.views import stable

# capture pairs (current, view) of capture_grid(default_rng(0)) whose inliers changed with
# NumPy's AVX-512 loops turned off under estimator 7 (its column check's argpartition), the
# feasibility of all but three of them
PAIRS = [(3, 8), (35, 136), (71, 152), (71, 224), (75, 152), (99, 128), (119, 216),
         (127, 152), (131, 200), (143, 136)]  # fmt: skip

# capture pairs of the teaching experiment's grid (capture_grid(default_rng([0, 0]))) whose
# estimates changed with OpenBLAS's kernel under estimator 9 (of 6,000 drawn: with the
# Haswell, Sandybridge or Prescott kernel against the SkylakeX one), two in their feasibility
BLAS_PAIRS = [(84, 115), (85, 190), (91, 190), (162, 192), (228, 100)]

_SCRIPT = """
import hashlib, json, sys
import numpy as np
from core.views.capture import capture_grid
from core.views.posediff import extract_features, pose_difference
from core.world import load_world
cap = capture_grid(load_world(), np.random.default_rng(json.loads(sys.argv[2])))
out = []
for s, v in json.loads(sys.argv[1]):
    d = pose_difference(extract_features(cap.panoramas[v]), extract_features(cap.panoramas[s]))
    out.append([d.feasible, d.inliers, repr(d.rotation), repr(d.direction), repr(d.distance)])
r = np.random.default_rng(0)  # a product that shows which kernel ran
a, b = r.standard_normal((64, 300)), r.standard_normal((300, 64))
print(json.dumps({
    "estimates": out,
    "panoramas": hashlib.sha256(cap.panoramas.tobytes()).hexdigest(),  # the renderer's too
    "product": (a.astype(np.float32) @ b.astype(np.float32)).sum(dtype=np.float64).hex(),
}))
"""


def _cpu_loops() -> list[str]:
    """The ``NPY_DISABLE_CPU_FEATURES`` settings that turn off loops this CPU has: its
    AVX-512 loops, then its AVX2 ones too (NumPy's private feature table: it has no public
    one)."""
    from numpy._core._multiarray_umath import __cpu_features__

    offs = []
    if __cpu_features__.get("X86_V4") or __cpu_features__.get("AVX512F"):
        offs.append("X86_V4 AVX512_ICL AVX512_SPR")
    if __cpu_features__.get("X86_V3"):
        offs.append("X86_V3 X86_V4 AVX512_ICL AVX512_SPR")
    return offs


def _blas_kernels() -> list[str]:
    """``OPENBLAS_CORETYPE`` kernels this x86 CPU can run, older than its own (NumPy's
    wheels carry OpenBLAS built for every x86 core type and pick one at start-up)."""
    from numpy._core._multiarray_umath import __cpu_features__

    if platform.machine() not in ("x86_64", "AMD64"):
        return []
    kernels = ["Prescott"]  # SSE3
    if __cpu_features__.get("AVX"):
        kernels.append("Sandybridge")
    if __cpu_features__.get("AVX2") and __cpu_features__.get("FMA3"):
        kernels.append("Haswell")
    return kernels


def _run(env: dict[str, str], pairs: list[tuple[int, int]], grid_seed: object = 0) -> dict:
    """``estimates``: the pairs' estimates on ``capture_grid(default_rng(grid_seed))``;
    ``panoramas``: the hash of its panoramas; ``product``: a float32 product's sum that tells
    the BLAS kernel apart."""
    command = [sys.executable, "-c", _SCRIPT, json.dumps(pairs), json.dumps(grid_seed)]
    done = subprocess.run(command, env=env, capture_output=True, text=True, check=True,
                          timeout=300)  # fmt: skip
    return json.loads(done.stdout.strip().splitlines()[-1])


def _estimates(env: dict[str, str]) -> list:
    return _run(env, PAIRS)["estimates"]


@pytest.mark.skipif(not _cpu_loops(), reason="the CPU has neither AVX-512 nor AVX2 loops")
def test_estimates_are_the_same_without_numpys_avx512_or_avx2_loops() -> None:
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    with_all = _estimates(env)
    assert len(with_all) == len(PAIRS)
    assert sum(e[0] for e in with_all) >= 3  # the pairs hold feasible ones and others
    for off in _cpu_loops():
        assert _estimates({**env, "NPY_DISABLE_CPU_FEATURES": off}) == with_all, off


@pytest.mark.skipif(not _blas_kernels(), reason="OPENBLAS_CORETYPE's names are x86 ones")
def test_estimates_are_the_same_with_any_blas_kernel() -> None:
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    env.pop("OPENBLAS_CORETYPE", None)
    own = _run(env, BLAS_PAIRS, [0, 0])
    assert sum(e[0] for e in own["estimates"]) >= 3
    products = {own["product"]}
    for kernel in _blas_kernels():
        other = _run({**env, "OPENBLAS_CORETYPE": kernel}, BLAS_PAIRS, [0, 0])
        same = (other["estimates"], other["panoramas"]) == (own["estimates"], own["panoramas"])
        assert same, kernel
        products.add(other["product"])
    assert len(products) > 1  # another kernel did run: its float32 product differs


def test_a_last_bit_does_not_survive_the_rounding() -> None:
    rng = np.random.default_rng(0)
    y, x = rng.uniform(-5, 5, 1000), rng.uniform(-5, 5, 1000)
    a = stable.arctan2(y, x)
    b = stable.arctan2(np.nextafter(y, np.inf), x)
    assert np.count_nonzero(np.arctan2(y, x) != np.arctan2(np.nextafter(y, np.inf), x)) > 100
    assert np.array_equal(a, b)
    assert np.max(np.abs(a - np.arctan2(y, x))) <= 0.5e-9 + 1e-15
    p = rng.uniform(0.01, 10, 1000)
    assert np.array_equal(stable.log(p), stable.log(np.nextafter(p, np.inf)))
    assert isinstance(stable.arctan2(1.0, 2.0), float)
    assert stable.arctan2(1.0, 1.0) == pytest.approx(np.pi / 4, abs=1e-9)
