"""The global route over the connectivity graph (host/route.py, shared/doorgraph.py)."""

from pathlib import Path

import pytest

from host.errors import InputError
from host.floorplan import load_floorplan, parse_floorplan
from host.route import Place, door_graph, plan_route

FP = load_floorplan(Path(__file__).with_name("loop.toml"))   # a-b-c in a row, hall h above


def test_edges_join_doors_of_a_common_room_weighted_by_distance():
    adj = door_graph(FP)
    names = [d.id for d in FP.doors]
    edges = {(names[u], names[v], w) for u, es in enumerate(adj) for v, w in es}
    assert ("ab", "bc", 4000) in edges              # through b: 4 m apart
    assert ("ah", "ch", 10000) in edges             # along the hall
    assert not any(u == "ab" and v == "ch" for u, v, _ in edges)   # no common room


def test_takes_the_shorter_way_and_the_long_way_round_when_a_door_is_blocked():
    start, goal = Place("a", 2.0, 2.0), Place("c", 10.0, 2.0)
    r = plan_route(FP, start, goal)
    assert r.doors == ("ab", "bc") and r.rooms == ("a", "b", "c")
    assert r.cost == pytest.approx(2.0 + 4.0 + 2.0)
    r2 = plan_route(FP, start, goal, blocked=frozenset({"bc"}))
    assert r2.doors == ("ah", "ch") and r2.rooms == ("a", "h", "c")
    assert plan_route(FP, start, goal, blocked=frozenset({"bc", "ch"})) is None


def test_same_room_goes_straight():
    r = plan_route(FP, Place("b", 5.0, 1.0), Place("b", 7.0, 3.0))
    assert r.doors == () and r.rooms == ("b",)


def test_a_room_weight_makes_the_hall_dearer():
    heavy = parse_floorplan({**{"name": "w"}, "rooms": [
        {"id": "a", "x": 0.0, "y": 0.0, "length": 4.0, "width": 4.0},
        {"id": "c", "x": 8.0, "y": 0.0, "length": 4.0, "width": 4.0},
        {"id": "b", "x": 4.0, "y": 0.0, "length": 4.0, "width": 4.0, "weight": 5.0},
        {"id": "h", "x": 0.0, "y": 4.0, "length": 12.0, "width": 2.0}],
        "doors": [d.__dict__ | {"rooms": list(d.rooms)} for d in FP.doors]}, "w.toml")
    r = plan_route(heavy, Place("a", 2.0, 2.0), Place("c", 10.0, 2.0))
    assert r.doors == ("ah", "ch")


@pytest.mark.parametrize("place, what", [
    (Place("nowhere", 1.0, 1.0), "unknown room"),
    (Place("a", 0.1, 2.0), "0.25 m inside the walls"),
    (Place("a", 5.0, 2.0), "0.25 m inside the walls"),
])
def test_bad_places_are_input_errors(place, what):
    with pytest.raises(InputError, match=what):
        plan_route(FP, place, Place("c", 10.0, 2.0))
