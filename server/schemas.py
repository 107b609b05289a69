"""Pydantic schemas of the HTTP API (kept apart from the ORM models in :mod:`storage.models`).

Units: metres, radians, seconds; poses are in the world frame (+Z up, x forward).
"""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Literal, get_args

from pydantic import BaseModel, ConfigDict, Field, model_validator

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
MAX_ROW_ID = 2**31 - 1
"""The largest id a row can have: ids are 32-bit integer columns (PostgreSQL's ``integer``).
A larger id in a request is refused (422) before it reaches the database, which would raise
(PostgreSQL above this, SQLite's driver above 2**63 - 1) and answer 500."""
RowIdItem = Annotated[int, Field(le=MAX_ROW_ID)]
"""A row id inside a request body (see :data:`MAX_ROW_ID`)."""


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
    mode: str = Field(description="manual, wander, or a controller: navigate, recycle, teach")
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
    example_ids: list[RowIdItem] | None = Field(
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


class TrainableOut(BaseModel):
    """What a training run of one kind would train on now (``GET /api/jobs/examples``)."""

    kind: str
    labelled: int = Field(description="labelled examples a run of this kind would use")
    needed: int = Field(description="the fewest a run needs")
    how_to_label: str = Field(description="where such examples come from")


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


# ---------------------------------------------------------------- teaching (issue #6)

MAX_TEACHER_SIGNAL = 10.0
"""The largest size of one reward or punishment (server.teaching.MAX_SIGNAL)."""


class TaskCreate(BaseModel):
    """``POST /api/tasks``: a new task (its name, 1 to 64 characters after stripping)."""

    model_config = ConfigDict(extra="forbid", str_strip_whitespace=True)

    name: str = Field(min_length=1, max_length=64, examples=["Room A"])


class TaskRename(BaseModel):
    """``PATCH /api/tasks/{task}``: the task's new name (1 to 64 characters after stripping)."""

    model_config = ConfigDict(extra="forbid", str_strip_whitespace=True)

    name: str = Field(min_length=1, max_length=64, examples=["Room B"])


class TaskOut(BaseModel):
    """A task the teacher teaches."""

    id: int
    name: str
    created_at: datetime
    running: bool = Field(description="the teaching controller drives the robot for it now")
    epsilon: float | None = Field(
        default=None, description="while running: the controller's exploration now (it decays)"
    )


class TeacherSignalIn(BaseModel):
    """The size of a reward or punishment (``/punish`` gives ``-value``)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    value: float = Field(default=1.0, ge=0.0, le=MAX_TEACHER_SIGNAL, strict=True,
                         description="a finite number, 0 to 10 (not a string or a boolean); "
                         "0 is a neutral signal")  # fmt: skip


class TeacherEventOut(BaseModel):
    """One stored teacher event: the views it set, their values before and after."""

    id: int
    created_at: datetime
    task: str
    step: int = Field(description="the live session's step when it was given")
    signal: float = Field(description="the reward (negative: punishment; 0 for an undo)")
    kind: Literal["reward", "punish", "undo"]
    reverts_event_id: int | None
    view_ids: list[int]
    values_before: list[float]
    values_after: list[float]


class TeachStartIn(BaseModel):
    """``POST /api/teach/{task}/start``: how much the robot explores at first (optional)."""

    model_config = ConfigDict(extra="forbid")

    epsilon: float | None = Field(
        default=None, ge=0.0, le=1.0, strict=True, examples=[0.0],
        description="the chance of passing over each feasible view when choosing a target, "
        "at first (it decays by 0.95 every 100 decisions): 0 follows the learned values alone "
        "(what the robot has learned); none: 0.99, the paper's start",
    )  # fmt: skip


class TeachRunOut(BaseModel):
    """``POST /api/teach/{task}/start`` and ``/stop``."""

    task: str
    mode: str = Field(description="the live session's mode after the command")
    epsilon: float | None = Field(
        default=None, description="the controller's exploration now (None once stopped)"
    )


class StoredViewOut(BaseModel):
    """A stored view with its value for every task."""

    id: int
    index: int = Field(description="its place in the map's view database")
    pose: PoseOut = Field(description="hidden truth, for plots only")
    values: dict[str, float] = Field(description="task name -> value")
    png: str = Field(description="URL of its panorama")


class ViewsOut(BaseModel):
    """``GET /api/views``: the live map's view database."""

    tasks: list[str]
    items: list[StoredViewOut]
    feasible: list[int] = Field(description="views feasible at the teaching controller's "
                                "last decision (empty when it is not running)")  # fmt: skip
    target: int | None


class GoalViewOut(BaseModel):
    """One of the task's highest-valued views."""

    id: int
    value: float
    png: str


class GoalViewsOut(BaseModel):
    task: str
    items: list[GoalViewOut]


# ---------------------------------------------------------------- navigation (issue 5)


class NavigateRequest(_Command):
    """``POST /api/navigate``: ``go`` to exactly one of node, room or landmark; or
    ``stop``; or ``kidnap`` (teleport the robot, telling neither odometry nor belief)."""

    action: Literal["go", "stop", "kidnap"] = "go"
    node: int | None = Field(default=None, description="a node index 0..N-1")
    room: str | None = Field(default=None, description="a room with an entrance node: A, B, Lab")
    landmark: str | None = Field(default=None, description="a named node: 1..6, A, B, Lab")
    observations: Literal["auto", "detector", "table1", "oracle"] = Field(
        default="auto", description="auto: the promoted detector if any, else Table 1 noise"
    )
    belief: Literal["keep", "odometry", "uniform"] = Field(
        default="keep", description="keep the current belief, or start it afresh"
    )

    @model_validator(mode="after")
    def _one_target(self) -> NavigateRequest:
        targets = [name for name in ("node", "room", "landmark") if getattr(self, name) is not None]
        if self.action == "go" and len(targets) != 1:
            raise ValueError("go needs exactly one of node, room or landmark")
        if self.action != "go" and targets:
            raise ValueError(f"{self.action} takes no {targets[0]}")
        return self


class NavigateOut(BaseModel):
    """What a navigate command did; for ``go``, the planned route from the believed node."""

    status: Literal["navigating", "stopped", "kidnapped"]
    goal: int | None = None
    goal_xy: list[float] | None = Field(default=None, description="metres")
    route: list[int] = Field(default_factory=list, description="node indices, goal included")
    believed_state: int | None = Field(default=None, description="state id node * 4 + heading")
    observations: str | None = None
    node: int | None = Field(default=None, description="kidnap: the node the robot is now at")
    heading: int | None = Field(default=None, description="kidnap: 0 E, 1 N, 2 W, 3 S")
    true_pose: list[float] | None = Field(default=None, description="kidnap: x, y (m), theta (rad)")


class BeliefStateOut(BaseModel):
    """One (node, heading) state."""

    state: int = Field(description="node * 4 + heading")
    node: int
    heading: int = Field(description="0 east, 1 north, 2 west, 3 south")
    xy: list[float] = Field(description="the node's position, metres")
    probability: float


class BeliefOut(BaseModel):
    """``GET /api/belief``: the navigator's belief, parallel arrays over the S states."""

    n_states: int
    state_ids: list[int]
    node: list[int]
    heading: list[int]
    belief: list[float] = Field(description="sums to 1; uniform before any navigation")
    entropy: float = Field(description="bits")
    most_likely: BeliefStateOut
    true_state: BeliefStateOut = Field(description="hidden truth: nearest node and heading")
    status: str = Field(description="idle, navigating, arrived, stopped, unreachable, gave up")
    goal: int | None
    route: list[int] = Field(description="nodes from the most likely node to the goal")
    events: int = Field(description="observation events of the current run")
    step: int | None


class RecycleRequest(_Command):
    """``POST /api/recycle``: put the trash can at a named position and hunt for it."""

    position: str = Field(description="one of the map's can positions: A, B, C, D")


class RecycleOut(BaseModel):
    """The hunt that started."""

    status: Literal["hunting"]
    position: str
    can_xy: list[float] = Field(description="metres")
