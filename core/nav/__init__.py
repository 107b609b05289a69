"""core.nav: topological POMDP navigation (paper sections 2.2-2.3).

Modules: ``observation`` (eq. 3, Table 1), ``belief`` (eqs. 1-2), ``topology``
(states, noisy abstract actions), ``planner`` (routes and action choice).
"""

from core.nav.belief import (
    BeliefCollapse,
    correct,
    entropy,
    most_likely,
    predict,
    uniform,
    update,
    update_or_reset,
)
from core.nav.observation import TABLE1, ObservationModel, decode_features, encode_features
from core.nav.planner import (
    ARRIVED,
    UNREACHABLE,
    distances_to_goal,
    next_action,
    policy,
    shortest_route,
)
from core.nav.topology import (
    ACTIONS,
    ActionNoise,
    TopologicalModel,
    estimate_action_noise,
    grid_layout,
    neighbor_features,
)

__all__ = [
    "ACTIONS",
    "ARRIVED",
    "TABLE1",
    "UNREACHABLE",
    "ActionNoise",
    "BeliefCollapse",
    "ObservationModel",
    "TopologicalModel",
    "correct",
    "decode_features",
    "distances_to_goal",
    "encode_features",
    "entropy",
    "estimate_action_noise",
    "grid_layout",
    "most_likely",
    "neighbor_features",
    "next_action",
    "policy",
    "predict",
    "shortest_route",
    "uniform",
    "update",
    "update_or_reset",
]
