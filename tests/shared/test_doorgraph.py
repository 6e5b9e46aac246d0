"""The door-graph search (shared/doorgraph.py) against networkx, under CPython and under the
real MicroPython with the same answers (the AGV runs this code on board)."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import networkx as nx
import pytest
from hypothesis import given, settings, strategies as st

from shared.doorgraph import shortest_path

ROOT = Path(__file__).parents[2]


@st.composite
def graphs(draw):
    n = draw(st.integers(2, 25))
    edges = draw(st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, n - 1),
                                    st.integers(1, 50_000)), max_size=80))
    edges = [(u, v, w) for u, v, w in edges if u != v]
    src, dst = draw(st.integers(0, n - 1)), draw(st.integers(0, n - 1))
    return n, edges, src, dst


def _adj(n, edges):
    adj = [[] for _ in range(n)]
    for u, v, w in edges:
        adj[u].append((v, w))
        adj[v].append((u, w))
    return adj


def _nx(n, edges):
    g = nx.Graph()
    g.add_nodes_from(range(n))
    for u, v, w in edges:              # parallel edges: the cheapest one counts
        if not g.has_edge(u, v) or g[u][v]["weight"] > w:
            g.add_edge(u, v, weight=w)
    return g


@given(graphs())
def test_costs_equal_networkx_and_paths_are_real(case):
    n, edges, src, dst = case
    cost, path = shortest_path(n, _adj(n, edges), src, dst)
    g = _nx(n, edges)
    if not nx.has_path(g, src, dst):
        assert cost is None and path == []
        return
    assert cost == nx.dijkstra_path_length(g, src, dst)
    assert path[0] == src and path[-1] == dst
    assert sum(g[a][b]["weight"] for a, b in zip(path, path[1:])) == cost


@given(graphs(), st.data())
def test_blocked_edges_are_avoided(case, data):
    n, edges, src, dst = case
    if not edges:
        return
    u, v, _ = data.draw(st.sampled_from(edges))
    cost, path = shortest_path(n, _adj(n, edges), src, dst, blocked={(u, v)})
    g = _nx(n, edges)
    g.remove_edge(u, v)
    if not nx.has_path(g, src, dst):
        assert cost is None
    else:
        assert cost == nx.dijkstra_path_length(g, src, dst)
        assert all({a, b} != {u, v} for a, b in zip(path, path[1:]))


def _micropython():
    mp = shutil.which("micropython") or os.path.join(os.path.dirname(sys.executable),
                                                     "micropython")
    if not os.path.exists(mp):
        if os.environ.get("CI"):
            pytest.fail("micropython is not installed (make setup installs it)")
        pytest.skip("micropython is not installed")
    return mp


@settings(max_examples=1)
@given(st.lists(graphs(), min_size=40, max_size=40))
def test_micropython_gives_the_same_answers(cases):
    """Forty random graphs, one MicroPython process: identical costs and paths."""
    want = []
    for n, edges, src, dst in cases:
        cost, path = shortest_path(n, _adj(n, edges), src, dst)
        want.append([cost, path])
    script = (
        "import sys, json\n"
        "sys.path.insert(0, %r)\n"
        "from shared.doorgraph import shortest_path\n"
        "cases = json.loads(sys.stdin.read())\n"
        "out = []\n"
        "for n, edges, src, dst in cases:\n"
        "    adj = [[] for _ in range(n)]\n"
        "    for u, v, w in edges:\n"
        "        adj[u].append((v, w))\n"
        "        adj[v].append((u, w))\n"
        "    c, p = shortest_path(n, adj, src, dst)\n"
        "    out.append([c, p])\n"
        "print(json.dumps(out))\n" % str(ROOT))
    r = subprocess.run([_micropython(), "-c", script], input=json.dumps(cases),
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout) == want
