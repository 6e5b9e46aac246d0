"""The connectivity graph's shortest path (paper section 2.1), written once for both sides.

Nodes are doors (and, for an order, the start S and the goal G); an edge joins two doors that
open into a common free area, weighted by the distance between their centres times that
area's weight. The AGV runs this search on board; the host runs the very same code for
``bengala route``. MicroPython-compatible: integer weights (mm x weight, Q0), lists only.

Dijkstra with an O(n^2) selection: floorplans have tens of doors, and the selection needs no
heap. Ties are broken deterministically: among nodes at equal distance the lowest index is
settled first, and a node keeps the first predecessor that reached it at its final distance
(relaxations must be strictly shorter to replace it).
"""

INF = 1 << 60


def shortest_path(n, adj, src, dst, blocked=None):
    """Cheapest path from src to dst over ``n`` nodes.

    :param adj: ``adj[u]`` is a list of ``(v, w)`` edges, ``w`` > 0 (an undirected edge
        appears in both lists)
    :param blocked: optional set of ``(u, v)`` pairs (either order) not to use
    :return: ``(cost, [src, ..., dst])``, or ``(None, [])`` when dst cannot be reached
    """
    dist = [INF] * n
    prev = [-1] * n
    done = [False] * n
    dist[src] = 0
    for _ in range(n):
        u = -1
        best = INF
        for k in range(n):
            if not done[k] and dist[k] < best:
                best = dist[k]
                u = k
        if u < 0 or u == dst:
            break
        done[u] = True
        for v, w in adj[u]:
            if blocked and ((u, v) in blocked or (v, u) in blocked):
                continue
            d = best + w
            if d < dist[v]:
                dist[v] = d
                prev[v] = u
    if dist[dst] >= INF:
        return None, []
    path = [dst]
    while path[-1] != src:
        path.append(prev[path[-1]])
    path.reverse()
    return dist[dst], path
