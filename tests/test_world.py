"""The floor-plan format: the built-in map, and one clear error per kind of mistake."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest

from core.world import MapError, load_world, world_from_dict


def corridor_map() -> dict:
    """A 10 m x 2 m corridor with a room to the north through an open door."""
    return {
        "name": "tiny",
        "walls": [
            {"id": "south", "a": [0, 0], "b": [10, 0], "material": "smooth"},
            {"id": "north", "a": [10, 2], "b": [0, 2], "material": "smooth"},
            {"id": "west", "a": [0, 2], "b": [0, 0], "material": "rough"},
            {"id": "east", "a": [10, 0], "b": [10, 2], "material": "rough"},
            {"id": "room_w", "a": [3, 2], "b": [3, 6]},
            {"id": "room_n", "a": [3, 6], "b": [7, 6]},
            {"id": "room_e", "a": [7, 6], "b": [7, 2]},
        ],
        "doors": [{"id": "d", "wall": "north", "center": [5, 2], "width": 0.9, "leads_to": "R"}],
        "rooms": [
            {"name": "C", "kind": "corridor", "polygon": [[0, 0], [10, 0], [10, 2], [0, 2]]},
            {"name": "R", "polygon": [[3, 2], [7, 2], [7, 6], [3, 6]]},
        ],
        "starts": {"home": {"x": 1, "y": 1, "theta": 0}},
        "landmarks": {"1": [1, 1]},
    }


def test_builtin_map_has_the_papers_places():
    world = load_world()
    assert {r.name for r in world.rooms if r.kind == "room"} == {"A", "B", "Lab"}
    assert 1100 <= 4 * len(world.nodes) <= 1400  # about 1200 states
    for name in ("1", "3", "4", "5", "6"):
        assert name in world.nodes.landmarks
    can = world.trash_can()
    assert can is not None and can.colour == "yellow" and sorted(can.positions) == list("ABCD")
    assert world.segments.smooth.mean() > 0.5 and not world.segments.smooth.all()
    # The loop 1-3-4-5-6-1 is connected through the node graph.
    neighbors = world.nodes.neighbors
    seen, frontier = {world.nodes.landmarks["1"]}, [world.nodes.landmarks["1"]]
    while frontier:
        node = frontier.pop()
        for nxt in neighbors[node]:
            if nxt >= 0 and nxt not in seen:
                seen.add(int(nxt))
                frontier.append(int(nxt))
    assert {world.nodes.landmarks[k] for k in "3456"} <= seen


def test_open_door_is_a_gap_and_closed_door_a_leaf():
    doc = corridor_map()
    world = world_from_dict(doc)
    north_pieces = world.segments.a[
        np.isclose(world.segments.a[:, 1], 2) & np.isclose(world.segments.b[:, 1], 2)
    ]
    assert len(north_pieces) == 2  # split around the open door
    doc["doors"][0]["open"] = False
    closed = world_from_dict(doc)
    assert (closed.segments.kind == 1).sum() == 1


def test_room_lookup_and_nodes_of_tiny_map():
    world = world_from_dict(corridor_map())
    assert world.room_at((5, 4)) == "R" and world.room_at((1, 1)) == "C"
    assert world.room_at((20, 20)) is None
    door_node = world.nodes.nearest((5, 2))
    assert np.allclose(world.nodes.xy[door_node], (5, 2))
    assert world.nodes.neighbors[door_node, 1] >= 0  # north, into the room


@pytest.mark.parametrize(
    ("mutate", "field", "words"),
    [
        (lambda d: d.pop("walls"), "walls", "missing"),
        (lambda d: d["walls"][0].pop("b"), "walls[0].b", "missing"),
        (lambda d: d["walls"][1].update(material="glass"), "walls[1].material", "glass"),
        (lambda d: d["doors"][0].update(wall="nowhere"), "doors[0].wall", "no wall"),
        (lambda d: d["doors"][0].update(center=[5, 1]), "doors[0].center", "not on the wall"),
        (lambda d: d["doors"][0].update(leads_to="Z"), "doors[0].leads_to", "no room"),
        (
            lambda d: d["rooms"][1].update(polygon=[[3, 2], [7, 6], [7, 2], [3, 6]]),
            "rooms[1].polygon",
            "crosses itself",
        ),
        (lambda d: d.update(nodes=[[1, 1], [5, 0.05]]), "nodes[1]", "inside a wall"),
        (lambda d: d["starts"]["home"].update(x=0.1), "starts.home", "inside a wall"),
        (lambda d: d["walls"].append(dict(d["walls"][0])), "walls[7].id", "duplicate"),
        (lambda d: d["landmarks"].update(far=[50, 50]), "landmarks.far", "no node"),
    ],
)
def test_each_map_error_names_its_field(mutate, field, words):
    doc = copy.deepcopy(corridor_map())
    mutate(doc)
    with pytest.raises(MapError) as excinfo:
        world_from_dict(doc)
    assert excinfo.value.field == field
    assert words in str(excinfo.value)


def test_invalid_json_file(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{ not json")
    with pytest.raises(MapError, match="not valid JSON"):
        load_world(bad)
    good = tmp_path / "good.json"
    good.write_text(json.dumps(corridor_map()))
    assert load_world(good).name == "tiny"
