"""The connection graph of a system: Gauss-Seidel order and cycles.

Nodes are components, edge A -> B when an output of A feeds an input of B. A Gauss-Seidel
master steps a component after the components it depends on, so that it receives their
outputs at the *end* of the current communication step; that order is a topological order
of the graph. Where the graph has cycles (strongly connected components, SCCs, with more
than one node or a self-loop) no such order exists: a component of the cycle must take
some inputs from the previous communication point. The order returned here steps the SCCs
in topological order (Tarjan's algorithm gives them in reverse topological order) and the
members of one SCC in the given node order; the cycles are returned so that the master can
report them.
"""

from __future__ import annotations

from typing import Iterable, Sequence

__all__ = ["strongly_connected_components", "gauss_seidel_order", "feedthrough_loops"]


def strongly_connected_components(nodes: Sequence[str], edges: Iterable[tuple[str, str]]
                                  ) -> list[list[str]]:
    """SCCs of the directed graph, in topological order (sources first).

    Tarjan (1972), iterative. Members of each SCC and SCCs without mutual order keep the
    order of ``nodes``.
    """
    succ: dict[str, list[str]] = {n: [] for n in nodes}
    for a, b in edges:
        if b not in succ[a]:
            succ[a].append(b)
    rank = {n: i for i, n in enumerate(nodes)}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    out: list[list[str]] = []
    counter = 0
    for root in nodes:
        if root in index:
            continue
        work = [(root, iter(sorted(succ[root], key=rank.__getitem__)))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            node, it = work[-1]
            advanced = False
            for nxt in it:
                if nxt not in index:
                    index[nxt] = low[nxt] = counter
                    counter += 1
                    stack.append(nxt)
                    on_stack.add(nxt)
                    work.append((nxt, iter(sorted(succ[nxt], key=rank.__getitem__))))
                    advanced = True
                    break
                if nxt in on_stack:
                    low[node] = min(low[node], index[nxt])
            if advanced:
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                scc = []
                while True:
                    m = stack.pop()
                    on_stack.discard(m)
                    scc.append(m)
                    if m == node:
                        break
                out.append(sorted(scc, key=rank.__getitem__))
    out.reverse()  # Tarjan emits SCCs in reverse topological order
    return _stable_topological(out, succ, rank)


def _stable_topological(sccs: list[list[str]], succ, rank) -> list[list[str]]:
    """Re-order a topological order of SCCs: among the ready ones, the earliest node first."""
    owner = {n: i for i, scc in enumerate(sccs) for n in scc}
    preds = {i: set() for i in range(len(sccs))}
    for a, targets in succ.items():
        for b in targets:
            if owner[a] != owner[b]:
                preds[owner[b]].add(owner[a])
    done: set[int] = set()
    order: list[list[str]] = []
    while len(order) < len(sccs):
        ready = [i for i in range(len(sccs)) if i not in done and preds[i] <= done]
        best = min(ready, key=lambda i: rank[sccs[i][0]])
        done.add(best)
        order.append(sccs[best])
    return order


def gauss_seidel_order(nodes: Sequence[str], edges: Iterable[tuple[str, str]]
                       ) -> tuple[tuple[str, ...], tuple[tuple[str, ...], ...]]:
    """A Gauss-Seidel stepping order and the cycles of the graph.

    Returns
    -------
    order : tuple of str
        All nodes: SCCs in topological order, members of an SCC in ``nodes`` order.
    cycles : tuple of tuple of str
        The SCCs that are cycles (two or more nodes, or one node feeding itself).
    """
    edges = list(edges)
    sccs = strongly_connected_components(nodes, edges)
    loops = {a for a, b in edges if a == b}
    cycles = tuple(tuple(s) for s in sccs if len(s) > 1 or s[0] in loops)
    order = tuple(n for s in sccs for n in s)
    return order, cycles


def feedthrough_loops(components, couplings) -> tuple[tuple[str, ...], ...]:
    """Direct-feedthrough (algebraic) loops of a system.

    Nodes are ``"<component>.<variable>"``; an edge runs from every connected output to the
    input it feeds, and from every input of a component to each of its outputs that depends
    on it directly (``Variable.dependencies``; ``None``, an output of a model description
    that lists no dependencies, depends on every input, as FMI 2.0 and 3.0 specify). Each
    strongly connected component with more than one node is a loop; returned as the input
    and output names along it, in graph order.
    """
    edges: list[tuple[str, str]] = []
    nodes: list[str] = []
    for comp in components.values():
        inputs = [v.name for v in comp.variables.values() if v.causality == "input"]
        for v in comp.variables.values():
            if v.causality == "output":
                deps = inputs if v.dependencies is None else [d for d in v.dependencies
                                                              if d in inputs]
                for d in deps:
                    edges.append((f"{comp.name}.{d}", f"{comp.name}.{v.name}"))
    for c in couplings:
        edges.append((f"{c.source}.{c.source_var.name}", f"{c.dest}.{c.dest_var.name}"))
    for a, b in edges:
        for n in (a, b):
            if n not in nodes:
                nodes.append(n)
    succ: dict[str, list[str]] = {n: [] for n in nodes}
    for a, b in edges:
        succ[a].append(b)
    loops = []
    for scc in strongly_connected_components(nodes, edges):
        if len(scc) > 1:
            loops.append(_cycle_through(scc, succ))
    return tuple(loops)


def _cycle_through(scc: list[str], succ) -> tuple[str, ...]:
    """A shortest cycle through the first node of ``scc`` (breadth-first inside it)."""
    inside, start = set(scc), scc[0]
    parent: dict[str, str] = {}
    queue, seen = [start], {start}
    while queue:
        node = queue.pop(0)
        for nxt in succ[node]:
            if nxt == start:
                path = [node]
                while path[-1] != start:
                    path.append(parent[path[-1]])
                return tuple(reversed(path))
            if nxt in inside and nxt not in seen:
                seen.add(nxt)
                parent[nxt] = node
                queue.append(nxt)
    return tuple(scc)  # pragma: no cover - an SCC always has such a cycle
