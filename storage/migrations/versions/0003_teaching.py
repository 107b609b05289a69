"""Create tasks, stored_views, view_values and teacher_events (teaching, issue #6).

Revision ID: 0003
Revises: 0002
Create Date: 2026-12-27

stored_views.panorama holds a (120, 720) uint8 grey panorama (86400 bytes, row-major);
teacher_events.view_ids_json, values_before_json and values_after_json are JSON lists.
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0003"
down_revision: str | Sequence[str] | None = "0002"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

# Frozen copies of the vocabularies and sizes at this revision.
TEACHER_EVENT_KINDS = ("reward", "punish", "undo")
PANORAMA_NBYTES = 120 * 720


def _one_of(column: str, values: tuple[str, ...]) -> str:
    quoted = ", ".join(f"'{value}'" for value in values)
    return f"{column} IN ({quoted})"


def _timestamp(name: str) -> sa.Column[object]:
    return sa.Column(name, sa.DateTime(timezone=True), nullable=False)


def upgrade() -> None:
    """Create the four tables and their indexes."""
    op.create_table(
        "tasks",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("name", sa.String(length=64), nullable=False),
        _timestamp("created_at"),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_tasks")),
        sa.UniqueConstraint("name", name=op.f("uq_tasks_name")),
    )
    op.create_table(
        "stored_views",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("map_id", sa.Integer(), nullable=False),
        sa.Column("view_index", sa.Integer(), nullable=False),
        sa.Column("panorama", sa.LargeBinary(), nullable=False),
        sa.Column("true_x", sa.Float(), nullable=False),
        sa.Column("true_y", sa.Float(), nullable=False),
        sa.Column("true_theta", sa.Float(), nullable=False),
        _timestamp("created_at"),
        sa.CheckConstraint(
            f"length(panorama) = {PANORAMA_NBYTES}", name=op.f("ck_stored_views_panorama_nbytes")
        ),
        sa.ForeignKeyConstraint(["map_id"], ["maps.id"], name=op.f("fk_stored_views_map_id_maps")),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_stored_views")),
        sa.UniqueConstraint("map_id", "view_index", name=op.f("uq_stored_views_map_id_view_index")),
    )
    op.create_index(op.f("ix_stored_views_map_id"), "stored_views", ["map_id"])
    op.create_table(
        "view_values",
        sa.Column("task_id", sa.Integer(), nullable=False),
        sa.Column("view_id", sa.Integer(), nullable=False),
        sa.Column("value", sa.Float(), nullable=False),
        sa.ForeignKeyConstraint(
            ["task_id"], ["tasks.id"], name=op.f("fk_view_values_task_id_tasks")
        ),
        sa.ForeignKeyConstraint(
            ["view_id"], ["stored_views.id"], name=op.f("fk_view_values_view_id_stored_views")
        ),
        sa.PrimaryKeyConstraint("task_id", "view_id", name=op.f("pk_view_values")),
    )
    op.create_table(
        "teacher_events",
        sa.Column("id", sa.Integer(), nullable=False),
        _timestamp("created_at"),
        sa.Column("task_id", sa.Integer(), nullable=False),
        sa.Column("step", sa.Integer(), nullable=False),
        sa.Column("signal", sa.Float(), nullable=False),
        sa.Column("kind", sa.String(length=8), nullable=False),
        sa.Column("reverts_event_id", sa.Integer(), nullable=True),
        sa.Column("view_ids_json", sa.Text(), nullable=False),
        sa.Column("values_before_json", sa.Text(), nullable=False),
        sa.Column("values_after_json", sa.Text(), nullable=False),
        sa.CheckConstraint(
            _one_of("kind", TEACHER_EVENT_KINDS), name=op.f("ck_teacher_events_kind")
        ),
        sa.ForeignKeyConstraint(
            ["task_id"], ["tasks.id"], name=op.f("fk_teacher_events_task_id_tasks")
        ),
        sa.ForeignKeyConstraint(
            ["reverts_event_id"],
            ["teacher_events.id"],
            name=op.f("fk_teacher_events_reverts_event_id_teacher_events"),
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_teacher_events")),
        sa.UniqueConstraint("reverts_event_id", name=op.f("uq_teacher_events_reverts_event_id")),
    )
    op.create_index(op.f("ix_teacher_events_task_id"), "teacher_events", ["task_id"])


def downgrade() -> None:
    """Drop the four tables (children first)."""
    op.drop_index(op.f("ix_teacher_events_task_id"), table_name="teacher_events")
    op.drop_table("teacher_events")
    op.drop_table("view_values")
    op.drop_index(op.f("ix_stored_views_map_id"), table_name="stored_views")
    op.drop_table("stored_views")
    op.drop_table("tasks")
