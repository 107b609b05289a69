"""Repository functions for maps, grid examples and camera examples.

Every function takes ``*, session``, adds and flushes, and never commits: the
caller owns the transaction (``with transaction(factory) as session: ...``).
Poses are ``(x m, y m, theta rad)`` in the world frame.
"""

from storage.errors import InvalidLabel, MapConflict, NotFound
from storage.repositories._common import MAX_PAGE, Pose
from storage.repositories.cameras import (
    add_camera_example,
    get_camera_example,
    list_camera_examples,
    set_camera_labels,
)
from storage.repositories.grids import (
    LabelCounts,
    add_grid_example,
    count_labels,
    get_grid_example,
    list_grid_examples,
    load_grid_dataset,
    set_grid_labels,
)
from storage.repositories.jobs import (
    add_trained_model,
    add_training_epoch,
    add_training_run,
    cancel_queued_run,
    claim_next_training_run,
    claim_training_run,
    finish_training_run,
    get_trained_model,
    get_training_run,
    labelled_example_ids,
    list_trained_models,
    list_training_epochs,
    list_training_runs,
    load_camera_dataset,
    promote_model,
    promoted_model,
    runs_with_status,
)
from storage.repositories.maps import get_or_create_map, map_digest
from storage.repositories.teach import (
    DuplicateTask,
    add_stored_views,
    add_teacher_event,
    count_teacher_events,
    create_task,
    ensure_task_values,
    get_stored_view,
    get_task_by_name,
    last_undoable_event,
    list_stored_views,
    list_tasks,
    list_teacher_events,
    set_task_values,
    task_values,
)

__all__ = [
    "MAX_PAGE",
    "InvalidLabel",
    "LabelCounts",
    "MapConflict",
    "NotFound",
    "Pose",
    "add_camera_example",
    "add_grid_example",
    "count_labels",
    "get_camera_example",
    "get_grid_example",
    "get_or_create_map",
    "list_camera_examples",
    "list_grid_examples",
    "load_grid_dataset",
    "map_digest",
    "set_camera_labels",
    "set_grid_labels",
    # training jobs
    "add_trained_model",
    "add_training_epoch",
    "add_training_run",
    "cancel_queued_run",
    "claim_next_training_run",
    "claim_training_run",
    "finish_training_run",
    "get_trained_model",
    "get_training_run",
    "labelled_example_ids",
    "list_trained_models",
    "list_training_epochs",
    "list_training_runs",
    "load_camera_dataset",
    "promote_model",
    "promoted_model",
    "runs_with_status",
    # teaching
    "DuplicateTask",
    "add_stored_views",
    "add_teacher_event",
    "count_teacher_events",
    "create_task",
    "ensure_task_values",
    "get_stored_view",
    "get_task_by_name",
    "last_undoable_event",
    "list_stored_views",
    "list_teacher_events",
    "list_tasks",
    "set_task_values",
    "task_values",
]
