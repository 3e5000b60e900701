"""Dependency graph of a task: topological order, levels and cycles.

Pure functions over part names, so they can be tested without a task file. An edge
``(before, after)`` says that ``before`` must be assembled first. Node order is the order in
which parts are declared in the task file; every result is deterministic in it.
"""

from __future__ import annotations

from collections.abc import Sequence

Edge = tuple[str, str]  # (prerequisite, dependent)


def topological_levels(nodes: Sequence[str], edges: Sequence[Edge]) -> list[list[str]]:
    """Kahn's algorithm, level by level: level 0 needs nothing, level k needs only levels < k.

    Within a level, parts keep their declaration order. Raises ValueError if the graph has a
    cycle (the loader reports cycles with :func:`find_cycles` before calling this).
    """
    index = {n: i for i, n in enumerate(nodes)}
    indeg = {n: 0 for n in nodes}
    succ: dict[str, list[str]] = {n: [] for n in nodes}
    for a, b in edges:
        succ[a].append(b)
        indeg[b] += 1
    level = [n for n in nodes if indeg[n] == 0]
    levels: list[list[str]] = []
    seen = 0
    while level:
        levels.append(level)
        seen += len(level)
        nxt: list[str] = []
        for a in level:
            for b in succ[a]:
                indeg[b] -= 1
                if indeg[b] == 0:
                    nxt.append(b)
        level = sorted(nxt, key=index.__getitem__)
    if seen != len(nodes):
        raise ValueError("dependency graph has a cycle")
    return levels


def find_cycles(nodes: Sequence[str], edges: Sequence[Edge]) -> list[list[str]]:
    """One cycle per strongly connected component that has one, as ``[a, b, ..., a]``.

    The path follows the *needs* direction (``a`` needs ``b`` first) and starts at the
    earliest-declared member, so the message reads like the task file.
    """
    index = {n: i for i, n in enumerate(nodes)}
    needs: dict[str, list[str]] = {n: [] for n in nodes}
    for before, after in edges:
        needs[after].append(before)
    for n in needs:
        needs[n].sort(key=index.__getitem__)

    cycles: list[list[str]] = []
    for comp in _strongly_connected(nodes, needs):
        members = set(comp)
        start = min(comp, key=index.__getitem__)
        if len(comp) == 1 and start not in needs[start]:
            continue
        path = _path_back(start, needs, members)
        cycles.append(path)
    cycles.sort(key=lambda c: index[c[0]])
    return cycles


def _path_back(start: str, adj: dict[str, list[str]], members: set[str]) -> list[str]:
    """Shortest path start -> ... -> start inside one strongly connected component (BFS)."""
    parent: dict[str, str] = {}
    frontier = [start]
    while frontier:
        nxt = []
        for a in frontier:
            for b in adj[a]:
                if b not in members:
                    continue
                if b == start:
                    path = [start]
                    node = a
                    while node != start:
                        path.append(node)
                        node = parent[node]
                    return [start, *reversed(path[1:]), start] if len(path) > 1 else [start, start]
                if b not in parent:
                    parent[b] = a
                    nxt.append(b)
        frontier = nxt
    raise AssertionError("no cycle through a strongly connected node")  # pragma: no cover


def _strongly_connected(nodes: Sequence[str], adj: dict[str, list[str]]) -> list[list[str]]:
    """Tarjan's algorithm, iterative (task files are small, but recursion limits are silly)."""
    counter = 0
    low: dict[str, int] = {}
    num: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []
    for root in nodes:
        if root in num:
            continue
        work = [(root, 0)]
        while work:
            v, i = work.pop()
            if i == 0:
                num[v] = low[v] = counter
                counter += 1
                stack.append(v)
                on_stack.add(v)
            recurse = False
            for j in range(i, len(adj[v])):
                w = adj[v][j]
                if w not in num:
                    work.append((v, j + 1))
                    work.append((w, 0))
                    recurse = True
                    break
                if w in on_stack:
                    low[v] = min(low[v], num[w])
            if recurse:
                continue
            if low[v] == num[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                out.append(comp)
            if work:
                parent = work[-1][0]
                low[parent] = min(low[parent], low[v])
    return out
