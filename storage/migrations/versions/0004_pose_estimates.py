"""Create pose_estimates: cached pose differences of an experiment's captures (issue #6).

Revision ID: 0004
Revises: 0003
Create Date: 2026-12-14
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0004"
down_revision: str | Sequence[str] | None = "0003"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    """Create the table and its index."""
    op.create_table(
        "pose_estimates",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("map_id", sa.Integer(), nullable=False),
        sa.Column("cache_key", sa.String(length=200), nullable=False),
        sa.Column("capture_index", sa.Integer(), nullable=False),
        sa.Column("view_index", sa.Integer(), nullable=False),
        sa.Column("rotation", sa.Float(), nullable=False),
        sa.Column("direction", sa.Float(), nullable=True),
        sa.Column("matches", sa.Integer(), nullable=False),
        sa.Column("inliers", sa.Integer(), nullable=False),
        sa.Column("fraction", sa.Float(), nullable=False),
        sa.Column("parallax", sa.Float(), nullable=True),
        sa.Column("at_view", sa.Boolean(), nullable=False),
        sa.Column("feasible", sa.Boolean(), nullable=False),
        sa.Column("distance", sa.Float(), nullable=True),
        sa.Column("geometry", sa.Float(), nullable=False),
        sa.ForeignKeyConstraint(
            ["map_id"], ["maps.id"], name=op.f("fk_pose_estimates_map_id_maps")
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_pose_estimates")),
        sa.UniqueConstraint(
            "map_id",
            "cache_key",
            "capture_index",
            "view_index",
            name=op.f("uq_pose_estimates_map_id_cache_key_capture_index_view_index"),
        ),
    )
    op.create_index(op.f("ix_pose_estimates_map_id"), "pose_estimates", ["map_id"])


def downgrade() -> None:
    """Drop the table."""
    op.drop_index(op.f("ix_pose_estimates_map_id"), table_name="pose_estimates")
    op.drop_table("pose_estimates")
