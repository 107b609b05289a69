"""Create maps, grid_examples and camera_examples.

Revision ID: 0001
Revises:
Create Date: 2026-12-13

Blob layouts (see storage.blobs): grid_examples.occupancy_logodds is a (32, 32)
little-endian float32 log-odds grid, row-major, 4096 bytes; camera_examples.image
is a (100, 100, 3) uint8 RGB image, row-major, 30000 bytes.
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0001"
down_revision: str | Sequence[str] | None = None
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

# Frozen copies of the vocabularies at this revision: a migration must not change
# when core.labels does.
FEATURES = ("wall", "opening", "door", "undefined")
DIRECTIONS = ("front", "left", "back", "right")
LABELLERS = ("human", "oracle")
SOURCES = ("live", "collect", "experiment")


def _one_of(column: str, values: tuple[str, ...]) -> str:
    quoted = ", ".join(f"'{value}'" for value in values)
    return f"{column} IN ({quoted})"


def _timestamp(name: str, *, nullable: bool) -> sa.Column[object]:
    return sa.Column(name, sa.DateTime(timezone=True), nullable=nullable)


def _pose_columns() -> list[sa.Column[object]]:
    return [sa.Column(f"true_{axis}", sa.Float(), nullable=False) for axis in ("x", "y", "theta")]


def upgrade() -> None:
    """Create the three tables and their indexes."""
    op.create_table(
        "maps",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("name", sa.String(length=128), nullable=False),
        sa.Column("sha256", sa.String(length=64), nullable=False),
        sa.Column("map_json", sa.Text(), nullable=False),
        _timestamp("created_at", nullable=False),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_maps")),
        sa.UniqueConstraint("name", name=op.f("uq_maps_name")),
        sa.UniqueConstraint("sha256", name=op.f("uq_maps_sha256")),
    )
    op.create_table(
        "grid_examples",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("map_id", sa.Integer(), nullable=False),
        sa.Column("seed", sa.Integer(), nullable=False),
        _timestamp("created_at", nullable=False),
        sa.Column("labeller", sa.String(length=16), nullable=True),
        _timestamp("labelled_at", nullable=True),
        sa.Column("occupancy_logodds", sa.LargeBinary(), nullable=False),
        *_pose_columns(),
        *(sa.Column(f"odom_{axis}", sa.Float(), nullable=False) for axis in ("x", "y", "theta")),
        *(
            sa.Column(f"{kind}_{direction}", sa.String(length=16), nullable=True)
            for kind in ("label", "oracle")
            for direction in DIRECTIONS
        ),
        sa.Column("source", sa.String(length=16), nullable=False),
        *(
            sa.CheckConstraint(
                _one_of(f"{kind}_{direction}", FEATURES),
                name=op.f(f"ck_grid_examples_{kind}_{direction}"),
            )
            for kind in ("label", "oracle")
            for direction in DIRECTIONS
        ),
        sa.CheckConstraint(_one_of("labeller", LABELLERS), name=op.f("ck_grid_examples_labeller")),
        sa.CheckConstraint(_one_of("source", SOURCES), name=op.f("ck_grid_examples_source")),
        sa.CheckConstraint(
            "length(occupancy_logodds) = 4096", name=op.f("ck_grid_examples_grid_nbytes")
        ),
        sa.ForeignKeyConstraint(["map_id"], ["maps.id"], name=op.f("fk_grid_examples_map_id_maps")),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_grid_examples")),
    )
    op.create_index(op.f("ix_grid_examples_map_id"), "grid_examples", ["map_id"])
    op.create_index(op.f("ix_grid_examples_labelled_at"), "grid_examples", ["labelled_at"])
    op.create_table(
        "camera_examples",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("map_id", sa.Integer(), nullable=False),
        sa.Column("seed", sa.Integer(), nullable=False),
        _timestamp("created_at", nullable=False),
        sa.Column("labeller", sa.String(length=16), nullable=True),
        _timestamp("labelled_at", nullable=True),
        sa.Column("image", sa.LargeBinary(), nullable=False),
        *_pose_columns(),
        sa.Column("can_position", sa.String(length=64), nullable=True),
        *(
            sa.Column(f"label_{name}", sa.Boolean(), nullable=True)
            for name in ("left", "front", "right", "far", "near", "very_near")
        ),
        sa.Column("can_bearing_rad", sa.Float(), nullable=True),
        sa.Column("can_distance_m", sa.Float(), nullable=True),
        sa.CheckConstraint(
            _one_of("labeller", LABELLERS), name=op.f("ck_camera_examples_labeller")
        ),
        sa.CheckConstraint("length(image) = 30000", name=op.f("ck_camera_examples_image_nbytes")),
        sa.ForeignKeyConstraint(
            ["map_id"], ["maps.id"], name=op.f("fk_camera_examples_map_id_maps")
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_camera_examples")),
    )
    op.create_index(op.f("ix_camera_examples_map_id"), "camera_examples", ["map_id"])
    op.create_index(op.f("ix_camera_examples_labelled_at"), "camera_examples", ["labelled_at"])


def downgrade() -> None:
    """Drop the three tables (their indexes go with them)."""
    op.drop_table("camera_examples")
    op.drop_table("grid_examples")
    op.drop_table("maps")
