"""The pose difference gives the same estimates whichever loops NumPy picked for the CPU."""

from __future__ import annotations

import json
import os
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

_SCRIPT = """
import json, sys
import numpy as np
from core.views.capture import capture_grid
from core.views.posediff import extract_features, pose_difference
from core.world import load_world
cap = capture_grid(load_world(), np.random.default_rng(0))
out = []
for s, v in json.loads(sys.argv[1]):
    d = pose_difference(extract_features(cap.panoramas[v]), extract_features(cap.panoramas[s]))
    out.append([d.feasible, d.inliers, repr(d.rotation), repr(d.direction), repr(d.distance)])
print(json.dumps(out))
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


def _estimates(env: dict[str, str]) -> list:
    done = subprocess.run([sys.executable, "-c", _SCRIPT, json.dumps(PAIRS)], env=env,
                          capture_output=True, text=True, check=True, timeout=300)  # fmt: skip
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.mark.skipif(not _cpu_loops(), reason="the CPU has neither AVX-512 nor AVX2 loops")
def test_estimates_are_the_same_without_numpys_avx512_or_avx2_loops() -> None:
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    with_all = _estimates(env)
    assert len(with_all) == len(PAIRS)
    assert sum(e[0] for e in with_all) >= 3  # the pairs hold feasible ones and others
    for off in _cpu_loops():
        assert _estimates({**env, "NPY_DISABLE_CPU_FEATURES": off}) == with_all, off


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
