"""ORM models: maps, labelled occupancy-grid examples and camera examples.

Units: positions in metres, angles in radians, in the world frame (+Z up, x forward).
The *true* pose and the oracle's columns are hidden truth for evaluation; the
learners only ever see the grid or image, the odometric pose and the labels.
Blob layouts are documented in :mod:`storage.blobs`.
"""

from __future__ import annotations

import json
from datetime import UTC, datetime
from typing import Any

import numpy as np
import numpy.typing as npt
from sqlalchemy import (
    Boolean,
    CheckConstraint,
    DateTime,
    Dialect,
    Float,
    ForeignKey,
    Integer,
    LargeBinary,
    MetaData,
    String,
    Text,
    TypeDecorator,
    UniqueConstraint,
)
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship

from core.labels import DIRECTIONS, FEATURES
from storage.blobs import GRID_NBYTES, IMAGE_NBYTES, decode_grid, decode_image

LABELLERS: tuple[str, ...] = ("human", "oracle")
"""Who labelled an example; ``None`` while it is unlabelled."""

SOURCES: tuple[str, ...] = ("live", "collect", "experiment")
"""How a grid example was recorded: the live session, a collection job, an experiment."""

CAMERA_LABELS: tuple[str, ...] = ("left", "front", "right", "far", "near", "very_near")
"""The six multi-label booleans of a camera example, in index order 0..5."""

NAMING_CONVENTION = {
    "ix": "ix_%(column_0_label)s",
    "uq": "uq_%(table_name)s_%(column_0_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}


def utc_now() -> datetime:
    """The current time, timezone-aware in UTC."""
    return datetime.now(UTC)


class UTCDateTime(TypeDecorator[datetime]):
    """A timestamp stored in UTC and always read back timezone-aware.

    SQLite keeps no offset, so values are converted to UTC on the way in and
    tagged UTC on the way out; naive datetimes are refused rather than guessed.
    """

    impl = DateTime(timezone=True)
    cache_ok = True

    def process_bind_param(self, value: datetime | None, dialect: Dialect) -> datetime | None:
        """Convert to UTC; refuse naive datetimes."""
        if value is None:
            return None
        if value.tzinfo is None:
            raise ValueError(f"naive datetime {value!r}: timestamps must be timezone-aware")
        return value.astimezone(UTC)

    def process_result_value(self, value: Any, dialect: Dialect) -> datetime | None:
        """Tag naive values (SQLite) as UTC; normalise aware ones to UTC."""
        if value is None:
            return None
        if value.tzinfo is None:
            return value.replace(tzinfo=UTC)
        return value.astimezone(UTC)


def _one_of(column: str, values: tuple[str, ...]) -> str:
    """SQL for ``column IN (...)``, true also when the column is NULL."""
    quoted = ", ".join(f"'{value}'" for value in values)
    return f"{column} IN ({quoted})"


class Base(DeclarativeBase):
    """Declarative base with a naming convention so constraints have stable names."""

    metadata = MetaData(naming_convention=NAMING_CONVENTION)


class MapRow(Base):
    """A world map file, identified by its name and by the SHA-256 of its JSON text."""

    __tablename__ = "maps"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    name: Mapped[str] = mapped_column(String(128), unique=True)
    sha256: Mapped[str] = mapped_column(String(64), unique=True)
    """Hex SHA-256 of ``map_json`` encoded as UTF-8."""
    map_json: Mapped[str] = mapped_column(Text)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utc_now)

    def __repr__(self) -> str:
        return f"MapRow(id={self.id!r}, name={self.name!r}, sha256={self.sha256[:12]!r}...)"


class GridExample(Base):
    """One local occupancy grid seen at a pose, with its four direction labels.

    ``occupancy_logodds`` holds the ``(32, 32) float32`` log-odds grid as 4096
    little-endian bytes; use :attr:`grid` for the array. ``label_<direction>``
    columns are the learner's targets (one of ``FEATURES``); ``oracle_<direction>``
    the simulator's truth, kept for evaluation only. An example is *labelled*
    when ``labelled_at`` is set, and then all four label columns are set.
    """

    __tablename__ = "grid_examples"
    __table_args__ = (
        *(
            CheckConstraint(_one_of(f"{kind}_{direction}", FEATURES), name=f"{kind}_{direction}")
            for kind in ("label", "oracle")
            for direction in DIRECTIONS
        ),
        CheckConstraint(_one_of("labeller", LABELLERS), name="labeller"),
        CheckConstraint(_one_of("source", SOURCES), name="source"),
        CheckConstraint(f"length(occupancy_logodds) = {GRID_NBYTES}", name="grid_nbytes"),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    map_id: Mapped[int] = mapped_column(ForeignKey("maps.id"), index=True)
    seed: Mapped[int] = mapped_column(Integer)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utc_now)
    labeller: Mapped[str | None] = mapped_column(String(16))
    labelled_at: Mapped[datetime | None] = mapped_column(UTCDateTime(), index=True)
    occupancy_logodds: Mapped[bytes] = mapped_column(LargeBinary)
    true_x: Mapped[float] = mapped_column(Float)
    true_y: Mapped[float] = mapped_column(Float)
    true_theta: Mapped[float] = mapped_column(Float)
    odom_x: Mapped[float] = mapped_column(Float)
    odom_y: Mapped[float] = mapped_column(Float)
    odom_theta: Mapped[float] = mapped_column(Float)
    label_front: Mapped[str | None] = mapped_column(String(16))
    label_left: Mapped[str | None] = mapped_column(String(16))
    label_back: Mapped[str | None] = mapped_column(String(16))
    label_right: Mapped[str | None] = mapped_column(String(16))
    oracle_front: Mapped[str | None] = mapped_column(String(16))
    oracle_left: Mapped[str | None] = mapped_column(String(16))
    oracle_back: Mapped[str | None] = mapped_column(String(16))
    oracle_right: Mapped[str | None] = mapped_column(String(16))
    source: Mapped[str] = mapped_column(String(16))

    map: Mapped[MapRow] = relationship()

    @property
    def grid(self) -> npt.NDArray[np.float32]:
        """The ``(32, 32) float32`` log-odds grid (a fresh, writable copy)."""
        return decode_grid(self.occupancy_logodds)

    @property
    def labels(self) -> dict[str, str | None]:
        """``{direction: feature or None}`` in ``DIRECTIONS`` order."""
        return {direction: getattr(self, f"label_{direction}") for direction in DIRECTIONS}

    @property
    def oracle_labels(self) -> dict[str, str | None]:
        """The oracle's ``{direction: feature or None}`` in ``DIRECTIONS`` order."""
        return {direction: getattr(self, f"oracle_{direction}") for direction in DIRECTIONS}

    @property
    def true_pose(self) -> tuple[float, float, float]:
        """``(x m, y m, theta rad)`` in the world frame; hidden from learners."""
        return (self.true_x, self.true_y, self.true_theta)

    @property
    def odom_pose(self) -> tuple[float, float, float]:
        """The odometric estimate ``(x m, y m, theta rad)``."""
        return (self.odom_x, self.odom_y, self.odom_theta)

    def __repr__(self) -> str:
        return f"GridExample(id={self.id!r}, map_id={self.map_id!r}, labeller={self.labeller!r})"


class CameraExample(Base):
    """One ``(100, 100, 3) uint8`` RGB camera image with the trash-can multi-labels.

    ``image`` holds 30000 bytes (row-major, rows top to bottom, RGB interleaved);
    use :attr:`image_rgb` for the array. ``label_<name>`` for ``CAMERA_LABELS`` are
    NULL until labelled. ``can_bearing_rad`` (counter-clockwise from the robot's
    heading) and ``can_distance_m`` are hidden truth.
    """

    __tablename__ = "camera_examples"
    __table_args__ = (
        CheckConstraint(_one_of("labeller", LABELLERS), name="labeller"),
        CheckConstraint(f"length(image) = {IMAGE_NBYTES}", name="image_nbytes"),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    map_id: Mapped[int] = mapped_column(ForeignKey("maps.id"), index=True)
    seed: Mapped[int] = mapped_column(Integer)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utc_now)
    labeller: Mapped[str | None] = mapped_column(String(16))
    labelled_at: Mapped[datetime | None] = mapped_column(UTCDateTime(), index=True)
    image: Mapped[bytes] = mapped_column(LargeBinary)
    true_x: Mapped[float] = mapped_column(Float)
    true_y: Mapped[float] = mapped_column(Float)
    true_theta: Mapped[float] = mapped_column(Float)
    can_position: Mapped[str | None] = mapped_column(String(64))
    """Name of the trash can's position on the map; None on maps without a can."""
    label_left: Mapped[bool | None] = mapped_column()
    label_front: Mapped[bool | None] = mapped_column()
    label_right: Mapped[bool | None] = mapped_column()
    label_far: Mapped[bool | None] = mapped_column()
    label_near: Mapped[bool | None] = mapped_column()
    label_very_near: Mapped[bool | None] = mapped_column()
    can_bearing_rad: Mapped[float | None] = mapped_column(Float)
    can_distance_m: Mapped[float | None] = mapped_column(Float)

    map: Mapped[MapRow] = relationship()

    @property
    def image_rgb(self) -> npt.NDArray[np.uint8]:
        """The ``(100, 100, 3) uint8`` RGB image (a fresh, writable copy)."""
        return decode_image(self.image)

    @property
    def labels(self) -> dict[str, bool | None]:
        """``{name: bool or None}`` in ``CAMERA_LABELS`` order."""
        return {name: getattr(self, f"label_{name}") for name in CAMERA_LABELS}

    @property
    def true_pose(self) -> tuple[float, float, float]:
        """``(x m, y m, theta rad)`` in the world frame; hidden from learners."""
        return (self.true_x, self.true_y, self.true_theta)

    def __repr__(self) -> str:
        return f"CameraExample(id={self.id!r}, map_id={self.map_id!r}, labeller={self.labeller!r})"


# ---------------------------------------------------------------- training jobs

TRAINING_KINDS: tuple[str, ...] = ("features", "trashcan")
"""What a training run learns: the grid feature detector or the trash-can detector."""

RUN_STATUSES: tuple[str, ...] = ("queued", "running", "completed", "failed", "cancelled")
"""A training run's life: queued -> running -> completed | failed | cancelled."""

FINISHED_STATUSES: tuple[str, ...] = ("completed", "failed", "cancelled")
"""The statuses a run never leaves."""


class TrainingRun(Base):
    """One training job: its config, the examples it used, how it went and its checkpoint.

    ``config_json`` is the :class:`core.learn.TrainConfig` as a JSON object (what the job
    asked for, defaults filled in); ``example_ids_json`` the JSON list of the grid or camera
    example ids it trained and validated on, in order. ``checkpoint`` holds the bytes of
    :meth:`core.learn.Trainer.save_checkpoint` (a few hundred KiB at most), so a restarted
    server still has every trained net. ``stop_reason`` is the trainer's
    :class:`core.learn.TrainStatus` (``early_stopped``, ``target_reached``, ...).
    """

    __tablename__ = "training_runs"
    __table_args__ = (
        CheckConstraint(_one_of("kind", TRAINING_KINDS), name="kind"),
        CheckConstraint(_one_of("status", RUN_STATUSES), name="status"),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    kind: Mapped[str] = mapped_column(String(16))
    status: Mapped[str] = mapped_column(String(16), index=True)
    config_json: Mapped[str] = mapped_column(Text)
    example_ids_json: Mapped[str] = mapped_column(Text)
    dataset_digest: Mapped[str | None] = mapped_column(String(64))
    """Hex SHA-256 of the training and validation arrays (:func:`core.learn.dataset_digest`)."""
    created_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utc_now)
    started_at: Mapped[datetime | None] = mapped_column(UTCDateTime())
    finished_at: Mapped[datetime | None] = mapped_column(UTCDateTime())
    error: Mapped[str | None] = mapped_column(Text)
    stop_reason: Mapped[str | None] = mapped_column(String(32))
    epochs_run: Mapped[int] = mapped_column(Integer, default=0)
    best_val_accuracy: Mapped[float | None] = mapped_column(Float)
    """Fraction in [0, 1] on the held-out validation split; None without one."""
    checkpoint: Mapped[bytes | None] = mapped_column(LargeBinary, deferred=True)
    """Loaded on first access only, so that listing runs does not read every checkpoint."""
    checkpoint_nbytes: Mapped[int | None] = mapped_column(Integer)

    epochs: Mapped[list[TrainingEpoch]] = relationship(
        back_populates="run", order_by="TrainingEpoch.epoch", cascade="all, delete-orphan"
    )
    model: Mapped[TrainedModel | None] = relationship(viewonly=True)

    @property
    def config(self) -> dict[str, Any]:
        """The training config as a dict."""
        return json.loads(self.config_json)

    @property
    def example_ids(self) -> list[int]:
        """The example ids the run used, in order."""
        return json.loads(self.example_ids_json)

    def __repr__(self) -> str:
        return f"TrainingRun(id={self.id!r}, kind={self.kind!r}, status={self.status!r})"


class TrainingEpoch(Base):
    """The measures of one epoch of a run (see :class:`core.learn.EpochMetrics`).

    Losses are mean nats per output; ``train_total_error`` is the paper's sum of squared
    output errors; accuracies are fractions in [0, 1]; ``val_*`` are None without a
    validation split.
    """

    __tablename__ = "training_epochs"

    run_id: Mapped[int] = mapped_column(ForeignKey("training_runs.id"), primary_key=True)
    epoch: Mapped[int] = mapped_column(Integer, primary_key=True)
    train_loss: Mapped[float] = mapped_column(Float)
    train_total_error: Mapped[float] = mapped_column(Float)
    train_accuracy: Mapped[float] = mapped_column(Float)
    val_loss: Mapped[float | None] = mapped_column(Float)
    val_accuracy: Mapped[float | None] = mapped_column(Float)

    run: Mapped[TrainingRun] = relationship(back_populates="epochs")


class TrainedModel(Base):
    """A detector a completed run produced; its weights are the run's checkpoint.

    ``confusion_json`` (features) is the 4 x 4 count matrix ``[percept][true feature]`` in
    :data:`core.labels.FEATURES` order over the validation split's (grid, direction)
    patterns -- the navigator's observation model; for the trash can it is six 2 x 2
    matrices ``[predicted][true]`` (0 = off, 1 = on), one per output. At most one model
    per kind is ``promoted`` (the live detector).
    """

    __tablename__ = "models"
    __table_args__ = (CheckConstraint(_one_of("kind", TRAINING_KINDS), name="kind"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    run_id: Mapped[int] = mapped_column(ForeignKey("training_runs.id"), unique=True)
    kind: Mapped[str] = mapped_column(String(16))
    created_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utc_now)
    promoted: Mapped[bool] = mapped_column(default=False)
    promoted_at: Mapped[datetime | None] = mapped_column(UTCDateTime())
    val_accuracy: Mapped[float | None] = mapped_column(Float)
    confusion_json: Mapped[str | None] = mapped_column(Text)

    run: Mapped[TrainingRun] = relationship()

    @property
    def confusion(self) -> list[Any] | None:
        """The confusion matrix (see the class docstring), or None."""
        return None if self.confusion_json is None else json.loads(self.confusion_json)

    def __repr__(self) -> str:
        return f"TrainedModel(id={self.id!r}, kind={self.kind!r}, promoted={self.promoted!r})"


# ---------------------------------------------------------------- teaching (issue #6)

TEACHER_EVENT_KINDS: tuple[str, ...] = ("reward", "punish", "undo")
"""What a teacher event is: a reward or punishment (the signal's sign), or an undo."""

PANORAMA_SHAPE: tuple[int, int] = (120, 720)
PANORAMA_NBYTES = PANORAMA_SHAPE[0] * PANORAMA_SHAPE[1]
"""A stored view's panorama: ``(120, 720) uint8`` grey, row-major, 86400 bytes."""


class TeachTask(Base):
    """A task the teacher teaches by reward and punishment (``"Room A"``, ``"Lab"``)."""

    __tablename__ = "tasks"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    name: Mapped[str] = mapped_column(String(64), unique=True)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utc_now)

    def __repr__(self) -> str:
        return f"TeachTask(id={self.id!r}, name={self.name!r})"


class StoredView(Base):
    """One stored view of a map's view database: a panorama taken at an unknown pose.

    ``view_index`` is the view's place (0..V-1) in the map's database; ``panorama`` the
    ``(120, 720) uint8`` grey image (:attr:`panorama_grey`). The pose (metres, radians,
    world frame) is hidden truth, kept for plots and tests only: nothing that learns or
    navigates reads it.
    """

    __tablename__ = "stored_views"
    __table_args__ = (
        UniqueConstraint("map_id", "view_index", name="uq_stored_views_map_id_view_index"),
        CheckConstraint(f"length(panorama) = {PANORAMA_NBYTES}", name="panorama_nbytes"),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    map_id: Mapped[int] = mapped_column(ForeignKey("maps.id"), index=True)
    view_index: Mapped[int] = mapped_column(Integer)
    panorama: Mapped[bytes] = mapped_column(LargeBinary, deferred=True)
    true_x: Mapped[float] = mapped_column(Float)
    true_y: Mapped[float] = mapped_column(Float)
    true_theta: Mapped[float] = mapped_column(Float)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utc_now)

    @property
    def panorama_grey(self) -> npt.NDArray[np.uint8]:
        """The ``(120, 720) uint8`` panorama (a fresh, writable copy)."""
        if len(self.panorama) != PANORAMA_NBYTES:
            raise ValueError(f"panorama blob must be {PANORAMA_NBYTES} bytes")
        return np.frombuffer(self.panorama, dtype=np.uint8).reshape(PANORAMA_SHAPE).copy()

    @property
    def true_pose(self) -> tuple[float, float, float]:
        """``(x m, y m, theta rad)`` in the world frame; for plots and tests only."""
        return (self.true_x, self.true_y, self.true_theta)

    def __repr__(self) -> str:
        return f"StoredView(id={self.id!r}, map_id={self.map_id!r}, index={self.view_index!r})"


class ViewValue(Base):
    """The value of one stored view for one task (an entry of the paper's vector v)."""

    __tablename__ = "view_values"

    task_id: Mapped[int] = mapped_column(ForeignKey("tasks.id"), primary_key=True)
    view_id: Mapped[int] = mapped_column(ForeignKey("stored_views.id"), primary_key=True)
    value: Mapped[float] = mapped_column(Float)


class TeacherEvent(Base):
    """One teacher signal, append-only: what it changed, so that it can be undone.

    ``signal`` is the reward given (negative for a punishment, 0.0 for an undo);
    ``step`` the live session's step when it was given. ``view_ids_json`` is the JSON
    list of the stored views whose values it set, ``values_before_json`` and
    ``values_after_json`` their values before and after, in the same order. An undo
    names the event it reverts in ``reverts_event_id`` (each event is undone at most once).
    """

    __tablename__ = "teacher_events"
    __table_args__ = (CheckConstraint(_one_of("kind", TEACHER_EVENT_KINDS), name="kind"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utc_now)
    task_id: Mapped[int] = mapped_column(ForeignKey("tasks.id"), index=True)
    step: Mapped[int] = mapped_column(Integer)
    signal: Mapped[float] = mapped_column(Float)
    kind: Mapped[str] = mapped_column(String(8))
    reverts_event_id: Mapped[int | None] = mapped_column(
        ForeignKey("teacher_events.id"), unique=True
    )
    view_ids_json: Mapped[str] = mapped_column(Text)
    values_before_json: Mapped[str] = mapped_column(Text)
    values_after_json: Mapped[str] = mapped_column(Text)

    task: Mapped[TeachTask] = relationship()

    @property
    def view_ids(self) -> list[int]:
        return json.loads(self.view_ids_json)

    @property
    def values_before(self) -> list[float]:
        return json.loads(self.values_before_json)

    @property
    def values_after(self) -> list[float]:
        return json.loads(self.values_after_json)

    def __repr__(self) -> str:
        return f"TeacherEvent(id={self.id!r}, task_id={self.task_id!r}, kind={self.kind!r})"


class PoseEstimate(Base):
    """One cached pose-difference estimate between a capture pose and a stored view.

    An experiment captures panoramas on a grid and estimates the pose difference of every
    capture against every stored view once; ``cache_key`` names that capture set and the
    estimator (a new key for anything that changes the estimates). ``capture_index`` is the
    current pose's place in that set and ``view_index`` the stored view's (the teaching
    experiment's views are capture poses too). The fields are those
    of :class:`core.views.posediff.PoseDiff`; a NULL ``direction`` or ``distance`` is NaN,
    a NULL ``parallax`` infinity.
    """

    __tablename__ = "pose_estimates"
    __table_args__ = (
        UniqueConstraint(
            "map_id", "cache_key", "capture_index", "view_index",
            name="uq_pose_estimates_map_id_cache_key_capture_index_view_index",
        ),
    )  # fmt: skip

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    map_id: Mapped[int] = mapped_column(ForeignKey("maps.id"), index=True)
    cache_key: Mapped[str] = mapped_column(String(200))
    capture_index: Mapped[int] = mapped_column(Integer)
    view_index: Mapped[int] = mapped_column(Integer)
    rotation: Mapped[float] = mapped_column(Float)
    direction: Mapped[float | None] = mapped_column(Float)
    matches: Mapped[int] = mapped_column(Integer)
    inliers: Mapped[int] = mapped_column(Integer)
    fraction: Mapped[float] = mapped_column(Float)
    parallax: Mapped[float | None] = mapped_column(Float)
    at_view: Mapped[bool] = mapped_column(Boolean)
    feasible: Mapped[bool] = mapped_column(Boolean)
    distance: Mapped[float | None] = mapped_column(Float)
    geometry: Mapped[float] = mapped_column(Float)
