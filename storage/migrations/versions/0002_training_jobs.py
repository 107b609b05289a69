"""Create training_runs, training_epochs and models (the training jobs of issue #4).

Revision ID: 0002
Revises: 0001
Create Date: 2026-12-20

training_runs.checkpoint holds the bytes of core.learn.Trainer.save_checkpoint (a torch
file); config_json, example_ids_json and models.confusion_json are JSON text.
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0002"
down_revision: str | Sequence[str] | None = "0001"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

# Frozen copies of the vocabularies at this revision.
TRAINING_KINDS = ("features", "trashcan")
RUN_STATUSES = ("queued", "running", "completed", "failed", "cancelled")


def _one_of(column: str, values: tuple[str, ...]) -> str:
    quoted = ", ".join(f"'{value}'" for value in values)
    return f"{column} IN ({quoted})"


def _timestamp(name: str, *, nullable: bool) -> sa.Column[object]:
    return sa.Column(name, sa.DateTime(timezone=True), nullable=nullable)


def upgrade() -> None:
    """Create the three tables and their index."""
    op.create_table(
        "training_runs",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("kind", sa.String(length=16), nullable=False),
        sa.Column("status", sa.String(length=16), nullable=False),
        sa.Column("config_json", sa.Text(), nullable=False),
        sa.Column("example_ids_json", sa.Text(), nullable=False),
        sa.Column("dataset_digest", sa.String(length=64), nullable=True),
        _timestamp("created_at", nullable=False),
        _timestamp("started_at", nullable=True),
        _timestamp("finished_at", nullable=True),
        sa.Column("error", sa.Text(), nullable=True),
        sa.Column("stop_reason", sa.String(length=32), nullable=True),
        sa.Column("epochs_run", sa.Integer(), nullable=False),
        sa.Column("best_val_accuracy", sa.Float(), nullable=True),
        sa.Column("checkpoint", sa.LargeBinary(), nullable=True),
        sa.Column("checkpoint_nbytes", sa.Integer(), nullable=True),
        sa.CheckConstraint(_one_of("kind", TRAINING_KINDS), name=op.f("ck_training_runs_kind")),
        sa.CheckConstraint(_one_of("status", RUN_STATUSES), name=op.f("ck_training_runs_status")),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_training_runs")),
    )
    op.create_index(op.f("ix_training_runs_status"), "training_runs", ["status"])
    op.create_table(
        "training_epochs",
        sa.Column("run_id", sa.Integer(), nullable=False),
        sa.Column("epoch", sa.Integer(), nullable=False),
        sa.Column("train_loss", sa.Float(), nullable=False),
        sa.Column("train_total_error", sa.Float(), nullable=False),
        sa.Column("train_accuracy", sa.Float(), nullable=False),
        sa.Column("val_loss", sa.Float(), nullable=True),
        sa.Column("val_accuracy", sa.Float(), nullable=True),
        sa.ForeignKeyConstraint(
            ["run_id"], ["training_runs.id"], name=op.f("fk_training_epochs_run_id_training_runs")
        ),
        sa.PrimaryKeyConstraint("run_id", "epoch", name=op.f("pk_training_epochs")),
    )
    op.create_table(
        "models",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("run_id", sa.Integer(), nullable=False),
        sa.Column("kind", sa.String(length=16), nullable=False),
        _timestamp("created_at", nullable=False),
        sa.Column("promoted", sa.Boolean(), nullable=False),
        _timestamp("promoted_at", nullable=True),
        sa.Column("val_accuracy", sa.Float(), nullable=True),
        sa.Column("confusion_json", sa.Text(), nullable=True),
        sa.CheckConstraint(_one_of("kind", TRAINING_KINDS), name=op.f("ck_models_kind")),
        sa.ForeignKeyConstraint(
            ["run_id"], ["training_runs.id"], name=op.f("fk_models_run_id_training_runs")
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_models")),
        sa.UniqueConstraint("run_id", name=op.f("uq_models_run_id")),
    )


def downgrade() -> None:
    """Drop the three tables (children first)."""
    op.drop_table("models")
    op.drop_table("training_epochs")
    op.drop_table("training_runs")
