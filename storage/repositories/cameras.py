"""Camera examples: store, page and label RGB images with the six trash-can labels."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import numpy.typing as npt
from sqlalchemy.orm import Session

from storage.blobs import encode_image
from storage.errors import InvalidLabel, NotFound
from storage.models import CAMERA_LABELS, CameraExample, utc_now
from storage.repositories._common import as_pose, check_labeller, check_page, filtered, page


def add_camera_example(
    *,
    session: Session,
    map_id: int,
    seed: int,
    image_rgb: npt.ArrayLike,
    true_pose: Sequence[float],
    can_position: str | None,
    can_bearing_rad: float | None = None,
    can_distance_m: float | None = None,
    labels: Mapping[str, bool] | None = None,
    labeller: str | None = None,
) -> CameraExample:
    """Store a ``(100, 100, 3) uint8`` RGB image seen at ``true_pose``.

    ``can_bearing_rad`` / ``can_distance_m`` are hidden truth; ``labels`` (all six
    of ``CAMERA_LABELS``) with ``labeller`` labels the example at once.
    """
    if (labels is None) != (labeller is None):
        raise InvalidLabel("labels and labeller must be given together")
    x, y, theta = as_pose(true_pose, "true_pose")
    row = CameraExample(
        map_id=map_id,
        seed=int(seed),
        image=encode_image(image_rgb),
        true_x=x, true_y=y, true_theta=theta,
        can_position=can_position,
        can_bearing_rad=None if can_bearing_rad is None else float(can_bearing_rad),
        can_distance_m=None if can_distance_m is None else float(can_distance_m),
    )  # fmt: skip
    if labels is not None and labeller is not None:
        _apply_camera_labels(row, labels, labeller)
    session.add(row)
    session.flush()
    return row


def get_camera_example(*, session: Session, id: int) -> CameraExample | None:
    """The camera example with this id, or None."""
    return session.get(CameraExample, id)


def list_camera_examples(
    *,
    session: Session,
    labelled: bool | None = None,
    offset: int = 0,
    limit: int = 50,
    map_id: int | None = None,
) -> tuple[list[CameraExample], int]:
    """One page of camera examples in id order, and the total matching the filters."""
    check_page(offset, limit)
    return page(session, CameraExample, filtered(CameraExample, labelled, map_id), offset, limit)


def set_camera_labels(
    *, session: Session, id: int, labels: Mapping[str, bool], labeller: str
) -> CameraExample:
    """Set all six camera labels of example ``id``; validated before the row is touched."""
    checked = _checked_camera_labels(labels)
    check_labeller(labeller)
    row = session.get(CameraExample, id)
    if row is None:
        raise NotFound("camera_examples", id)
    _apply_camera_labels(row, checked, labeller)
    session.flush()
    return row


def _apply_camera_labels(row: CameraExample, labels: Mapping[str, bool], labeller: str) -> None:
    checked = _checked_camera_labels(labels)
    check_labeller(labeller)
    for name in CAMERA_LABELS:
        setattr(row, f"label_{name}", checked[name])
    row.labeller = labeller
    row.labelled_at = utc_now()


def _checked_camera_labels(labels: Mapping[str, bool]) -> dict[str, bool]:
    """All six camera labels, each a bool."""
    for name, value in labels.items():
        if name not in CAMERA_LABELS:
            raise InvalidLabel(f"unknown camera label {name!r}; expected one of {CAMERA_LABELS}")
        if not isinstance(value, bool | np.bool_):
            raise InvalidLabel(f"camera label {name!r} must be a bool, got {value!r}")
    missing = [name for name in CAMERA_LABELS if name not in labels]
    if missing:
        raise InvalidLabel(f"camera labels miss {missing}; all of {CAMERA_LABELS} are needed")
    return {name: bool(labels[name]) for name in CAMERA_LABELS}
