"""Pydantic schemas of the HTTP API (kept apart from the ORM models in :mod:`storage.models`).

Units: metres, radians, seconds; poses are in the world frame (+Z up, x forward).
"""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Literal, get_args

from pydantic import BaseModel, ConfigDict, Field

from core.labels import FEATURES
from server.live import MAX_SPEED, MAX_TURN_RATE, MODES
from storage.repositories import MAX_PAGE

Feature = Literal["wall", "opening", "door", "undefined"]
"""One of :data:`core.labels.FEATURES`."""
assert get_args(Feature) == FEATURES, "Feature must list core.labels.FEATURES in order"

Mode = Literal["manual", "wander"]
assert get_args(Mode) == MODES, "Mode must list server.live.MODES in order"

MAX_SEED = 2**31 - 1
"""Seeds are stored in 32-bit integer columns."""


# ---------------------------------------------------------------- health


class Health(BaseModel):
    """``GET /api/health``."""

    status: Literal["ok"]
    database: Literal["ok"]
    sim_running: bool = Field(description="whether the simulation thread is stepping")
    step: int = Field(description="simulator steps since the last reset")
    version: str


# ---------------------------------------------------------------- robot


class PoseOut(BaseModel):
    """A pose in the world frame."""

    x: float = Field(description="metres")
    y: float = Field(description="metres")
    theta: float = Field(description="radians, counter-clockwise from +x")


class VelocityOut(BaseModel):
    """The commanded velocity in manual mode."""

    v: float = Field(description="forward speed, m/s")
    omega: float = Field(description="turn rate, rad/s, + = left")


class GridSummary(BaseModel):
    """A summary of the (32, 32) local occupancy grid."""

    occupied_cells: int = Field(description="cells with occupancy probability > 0.7")
    free_cells: int = Field(description="cells with occupancy probability < 0.3")
    mean_logodds: float


class RobotState(BaseModel):
    """``GET /api/robot``: what the live robot senses and how it is driven."""

    step: int
    seed: int
    true_pose: PoseOut = Field(description="hidden truth")
    odometric_pose: PoseOut = Field(description="the robot's own estimate")
    sonar: list[float | None] = Field(description="16 ranges, metres (null: not a number)")
    specular: list[bool] = Field(description="16 flags: the echo was lost to specular reflection")
    bumpers: list[bool] = Field(description="8 bumper contacts")
    grid: GridSummary
    oracle: dict[str, Feature] = Field(description="the true feature per direction")
    mode: Mode
    paused: bool
    velocity: VelocityOut
    rate_hz: float = Field(description="the steps per second asked for")
    achieved_hz: float = Field(description="steps in the last second")


class _Command(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class DriveCommand(_Command):
    """Drive by hand at ``(v, omega)`` until told otherwise."""

    action: Literal["drive"]
    v: float = Field(ge=-MAX_SPEED, le=MAX_SPEED, description=f"m/s, |v| <= {MAX_SPEED}")
    omega: float = Field(
        ge=-MAX_TURN_RATE, le=MAX_TURN_RATE, description=f"rad/s, |omega| <= {MAX_TURN_RATE}"
    )


class StopCommand(_Command):
    """Stop and switch to manual driving."""

    action: Literal["stop"]


class WanderCommand(_Command):
    """Wander with obstacle avoidance."""

    action: Literal["wander"]


class PauseCommand(_Command):
    """Stop stepping the simulation (commands still apply)."""

    action: Literal["pause"]


class ResumeCommand(_Command):
    """Step again at the set rate."""

    action: Literal["resume"]


class StepCommand(_Command):
    """One simulation step now, paused or not."""

    action: Literal["step"]


class ResetCommand(_Command):
    """A new run; the current seed again when ``seed`` is null."""

    action: Literal["reset"]
    seed: int | None = Field(default=None, ge=0, le=MAX_SEED)


class RateCommand(_Command):
    """Steps per second."""

    action: Literal["rate"]
    hz: float = Field(ge=0.5, le=50.0, description="0.5 to 50 steps per second")


RobotCommand = Annotated[
    DriveCommand
    | StopCommand
    | WanderCommand
    | PauseCommand
    | ResumeCommand
    | StepCommand
    | ResetCommand
    | RateCommand,
    Field(discriminator="action"),
]
"""``POST /api/robot/command``: one command, told apart by ``action``."""


# ---------------------------------------------------------------- grids


class GridLabels(BaseModel):
    """One feature per direction."""

    model_config = ConfigDict(extra="forbid")

    front: Feature
    left: Feature
    back: Feature
    right: Feature


class GridLabelsIn(GridLabels):
    """``PUT /api/grids/{id}/labels``."""

    labeller: Literal["human", "oracle"] = "human"


class GridCapture(BaseModel):
    """``POST /api/grids``: capture the live grid, labelled at once if ``labels`` is given."""

    model_config = ConfigDict(extra="forbid")

    labels: GridLabels | None = None
    labeller: Literal["human", "oracle"] = "human"


class PartialLabels(BaseModel):
    """Labels per direction, null where unset."""

    front: Feature | None
    left: Feature | None
    back: Feature | None
    right: Feature | None


class GridSummaryOut(BaseModel):
    """A stored grid example without its values."""

    model_config = ConfigDict(from_attributes=True)

    id: int
    map_id: int
    seed: int
    source: str
    labeller: str | None
    labelled: bool
    labels: PartialLabels
    oracle_labels: PartialLabels = Field(description="hidden truth, for evaluation")
    true_pose: PoseOut = Field(description="hidden truth")
    odom_pose: PoseOut
    created_at: datetime
    labelled_at: datetime | None


class GridOut(GridSummaryOut):
    """A stored grid example with its ``(32, 32)`` log-odds (row 0 front, column 0 left)."""

    values: list[list[float]]


class GridPage(BaseModel):
    """One page of grid examples in id order."""

    items: list[GridSummaryOut]
    total: int
    offset: int
    limit: int = Field(le=MAX_PAGE)


class LabelCountsOut(BaseModel):
    """How often each feature was labelled per direction, over labelled grids."""

    by_direction: dict[str, dict[str, int]]
    labelled_grids: int
    total_grids: int


# ---------------------------------------------------------------- training jobs

JobKind = Literal["features", "trashcan"]
"""One of :data:`storage.models.TRAINING_KINDS`."""

JobStatus = Literal["queued", "running", "completed", "failed", "cancelled"]
"""One of :data:`storage.models.RUN_STATUSES`."""


class JobConfigIn(BaseModel):
    """Fields of :class:`core.learn.TrainConfig` to override; unset ones take the job's defaults
    (features: ``shared_quadrant``; trash can: ``trashcan`` with 16 hidden units; both hold
    out ``val_fraction = 0.2`` for validation)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    model: Literal["shared_quadrant", "whole_grid", "trashcan", "single_output"] | None = None
    optimizer: Literal["quickprop", "adam", "rprop"] | None = None
    lr: float | None = Field(default=None, gt=0.0, description="learning rate / step size")
    epochs: int | None = Field(default=None, ge=1, le=100_000)
    hidden: int | None = Field(default=None, ge=1, le=1024, description="hidden units")
    patience: int | None = Field(default=None, ge=0, description="0 = never stop early")
    seed: int | None = Field(default=None, ge=0, le=MAX_SEED)
    batch_size: int | None = Field(default=None, ge=1, description="null = full batch")
    weight_decay: float | None = Field(default=None, ge=0.0)
    val_fraction: float | None = Field(default=None, ge=0.0, lt=1.0)
    target_total_error: float | None = Field(default=None, gt=0.0)
    quickprop_mu: float | None = Field(default=None, gt=0.0)
    restore_best: bool | None = None


class JobCreate(BaseModel):
    """``POST /api/jobs``: train a detector on stored, labelled examples."""

    model_config = ConfigDict(extra="forbid")

    kind: JobKind
    config: JobConfigIn | None = None
    example_ids: list[int] | None = Field(
        default=None, description="grid (features) or camera (trashcan) example ids; null = all"
    )


class EpochOut(BaseModel):
    """One epoch's measures (fractions in [0, 1]; losses in nats per output)."""

    model_config = ConfigDict(from_attributes=True)

    epoch: int
    train_loss: float
    train_total_error: float = Field(description="sum of squared output errors (the paper's)")
    train_accuracy: float
    val_loss: float | None
    val_accuracy: float | None


class JobOut(BaseModel):
    """A training run, without its per-epoch metrics."""

    id: int
    kind: JobKind
    status: JobStatus
    config: dict[str, object] = Field(description="the full TrainConfig the run uses")
    n_examples: int
    dataset_digest: str | None
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None
    error: str | None
    stop_reason: str | None = Field(description="completed, early_stopped, target_reached, ...")
    epochs_run: int
    best_val_accuracy: float | None
    checkpoint_nbytes: int | None
    model_id: int | None = Field(description="the model a completed run produced")


class JobDetailOut(JobOut):
    """A training run with its example ids and per-epoch metrics."""

    example_ids: list[int]
    epochs: list[EpochOut]


class JobPage(BaseModel):
    """One page of training runs, newest first."""

    items: list[JobOut]
    total: int
    offset: int
    limit: int = Field(le=MAX_PAGE)


class ModelOut(BaseModel):
    """A trained detector."""

    id: int
    run_id: int
    kind: JobKind
    created_at: datetime
    promoted: bool
    promoted_at: datetime | None
    live: bool = Field(description="the server is running this model now")
    val_accuracy: float | None
    confusion: list[object] | None = Field(
        description="features: 4 x 4 counts [percept][true] in confusion_order; "
        "trashcan: one 2 x 2 [predicted][true] per output in confusion_order"
    )
    confusion_order: list[str]


class ModelPage(BaseModel):
    """One page of trained models, newest first."""

    items: list[ModelOut]
    total: int
    offset: int
    limit: int = Field(le=MAX_PAGE)
