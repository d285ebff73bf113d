"""Pictures of a diagram: Graphviz text, and SVG or PNG drawn by Graphviz or a plain layout.

Both work on the flattened diagram (:meth:`~cpgblocks.core.diagram.Diagram.flatten`): one box
per leaf block, subsystems as clusters around their leaves (Graphviz ``subgraph cluster_…``),
sampled blocks dashed and marked with their period, external inputs and outputs as ovals. The
plain layout (no Graphviz installed) puts each block in the column of its longest path from the
inputs, feedback edges ignored, and draws the clusters as boxes around their members.
"""

from __future__ import annotations

import html
import importlib
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from cpgblocks.core.atomic import atomic_path
from cpgblocks.core.declaration import SampledBlock
from cpgblocks.core.errors import DiagramError

if TYPE_CHECKING:  # annotations only: the diagram module imports this one
    from cpgblocks.core.diagram import Diagram, Flat

#: Picture formats of :func:`draw`, by file suffix.
FORMATS = ("svg", "png")
#: Plain layout: box size, gaps (SVG pixels) and the PNG's resolution.
BOX_W, BOX_H, GAP_X, GAP_Y, MARGIN, DPI = 160, 44, 40, 18, 24, 100


@dataclass
class Node:
    """One box of the picture: a leaf block (``path``) or an external port (``"in:u"``)."""

    key: str
    label: list[str]
    cluster: str  # the subsystem path holding it ("" at the top)
    kind: str  # "block", "sampled", "input" or "output"


def _period(seconds: float) -> str:
    return f"every {seconds * 1e3:g} ms" if seconds < 1 else f"every {seconds:g} s"


def graph(flat: Flat, depth: int | None = None
          ) -> tuple[list[Node], list[tuple[str, str, str]]]:
    """The nodes and the edges ``(source key, destination key, "port → port")``; with
    ``depth``, subsystems nested deeper than ``depth`` levels are one box each."""
    nodes = [Node(f"in:{n}", [n], "", "input") for n in flat.ext_inputs]
    key = {}
    collapsed: dict[str, int] = {}
    for path, leaf in flat.leaves.items():
        parts = path.split(".")
        if depth is not None and len(parts) > depth + 1:
            key[path] = ".".join(parts[:depth + 1])
            collapsed[key[path]] = collapsed.get(key[path], 0) + 1
            continue
        key[path] = path
        head, _, name = path.rpartition(".")
        sampled = isinstance(leaf.block, SampledBlock)
        label = [name, leaf.block.type_name] + ([_period(leaf.block.period)] if sampled else [])
        nodes.append(Node(path, label, head, "sampled" if sampled else "block"))
    for sub, count in collapsed.items():
        head, _, name = sub.rpartition(".")
        nodes.append(Node(sub, [name, f"subsystem, {count} blocks"], head, "subsystem"))
    nodes += [Node(f"out:{n}", [n], "", "output") for n in flat.ext_outputs]
    edges = []
    for (dst, dport), drv in flat.drivers.items():
        if drv[0] == "ext":
            edges.append((f"in:{drv[1]}", key[dst], dport))
        elif key[drv[1]] != key[dst]:
            edges.append((key[drv[1]], key[dst], f"{drv[2]} → {dport}"))
    edges += [(key[p], f"out:{n}", q) for n, (p, q) in flat.ext_outputs.items()]
    return nodes, list(dict.fromkeys(edges))


# -- Graphviz text ---------------------------------------------------------------------------
def _q(*lines: str) -> str:
    """A quoted DOT string; several lines joined by DOT's centred line break ``\\n``."""
    return '"' + "\\n".join(t.replace("\\", "\\\\").replace('"', '\\"')
                             for t in lines) + '"'


_DOT_STYLE = {
    "block": 'shape=box, style="rounded"',
    "sampled": 'shape=box, style="rounded,dashed"',
    "input": "shape=oval",
    "output": "shape=oval, peripheries=2",
    "subsystem": 'shape=box3d',
}


def to_dot(diagram: Diagram, depth: int | None = None) -> str:
    """The diagram as a Graphviz ``digraph`` (left to right); ``depth`` as in :func:`graph`."""
    nodes, edges = graph(diagram.flatten(), depth)
    lines = [f"digraph {_q(diagram.name)} {{", "  rankdir=LR;",
             '  node [fontname="Helvetica", fontsize=11];',
             '  edge [fontname="Helvetica", fontsize=9];']
    by_cluster: dict[str, list[Node]] = {}
    for n in nodes:
        by_cluster.setdefault(n.cluster, []).append(n)
    _dot_cluster("", by_cluster, lines, "  ")
    for src, dst, label in edges:
        lines.append(f"  {_q(src)} -> {_q(dst)} [label={_q(label)}];")
    lines.append("}")
    return "\n".join(lines) + "\n"


def _dot_cluster(path: str, by_cluster: dict[str, list[Node]], lines: list[str], ind: str):
    """The nodes of subsystem ``path``, then its subsystems as nested clusters."""
    for n in by_cluster.get(path, []):
        lines.append(f"{ind}{_q(n.key)} [label={_q(*n.label)}, "
                     f"{_DOT_STYLE[n.kind]}];")
    prefix = f"{path}." if path else ""
    subs = sorted({prefix + c[len(prefix):].split(".")[0] for c in by_cluster
                   if c and c.startswith(prefix)})
    for c in subs:
        lines.append(f"{ind}subgraph {_q('cluster_' + c)} {{")
        lines.append(f'{ind}  label={_q(c)}; style="rounded"; color="#8a94a6";')
        _dot_cluster(c, by_cluster, lines, ind + "  ")
        lines.append(f"{ind}}}")


# -- plain layout ----------------------------------------------------------------------------
def _columns(nodes: list[Node], edges: list[tuple[str, str, str]]) -> dict[str, int]:
    """Each node's column: its longest path from a source, edges closing a cycle ignored."""
    succ: dict[str, list[str]] = {n.key: [] for n in nodes}
    for s, d, _ in edges:
        succ[s].append(d)
    state: dict[str, int] = {}
    order: list[str] = []
    back: set[tuple[str, str]] = set()
    for root in succ:
        stack = [(root, iter(succ[root]))] if root not in state else []
        state.setdefault(root, 1)
        while stack:
            node, it = stack[-1]
            nxt = next(it, None)
            if nxt is None:
                state[node] = 2
                order.append(node)
                stack.pop()
            elif state.get(nxt) == 1:
                back.add((node, nxt))
            elif nxt not in state:
                state[nxt] = 1
                stack.append((nxt, iter(succ[nxt])))
    col = dict.fromkeys(succ, 0)
    for node in reversed(order):  # topological order of the forward edges
        for d in succ[node]:
            if (node, d) not in back:
                col[d] = max(col[d], col[node] + 1)
    return col


@dataclass
class Layout:
    """Box positions (top-left corners), the clusters' rectangles and the canvas size."""

    nodes: list[Node]
    edges: list[tuple[str, str, str]]
    xy: dict[str, tuple[float, float]]
    clusters: dict[str, tuple[float, float, float, float]]  # path -> x0, y0, x1, y1
    size: tuple[float, float]


def layout(diagram: Diagram, depth: int | None = None) -> Layout:
    """Columns by longest path; each subsystem its own band of rows, so clusters never
    overlap (a subsystem's band follows its parent's: bands are in path order)."""
    nodes, edges = graph(diagram.flatten(), depth)
    col = _columns(nodes, edges)
    bands: dict[str, dict[int, list[Node]]] = {}
    for n in nodes:
        band = n.cluster
        bands.setdefault(band, {}).setdefault(col[n.key], []).append(n)
    xy, top = {}, MARGIN + 14
    for band in sorted(bands):
        if band:
            top += 14 * (band.count(".") + 1)  # room for the cluster labels above
        rows = max(len(m) for m in bands[band].values())
        for c, members in bands[band].items():
            for r, n in enumerate(members):
                xy[n.key] = (MARGIN + c * (BOX_W + GAP_X), top + r * (BOX_H + GAP_Y))
        top += rows * (BOX_H + GAP_Y) + (GAP_Y if band else 0)
    clusters = {}
    paths = {p for n in nodes if n.cluster for p in _prefixes(n.cluster)}
    for p in sorted(paths):
        inside = [xy[n.key] for n in nodes if n.cluster == p or n.cluster.startswith(p + ".")]
        pad = 8 + 6 * sum(1 for q in paths if q.startswith(p + "."))
        clusters[p] = (min(x for x, _ in inside) - pad, min(y for _, y in inside) - pad - 12,
                       max(x for x, _ in inside) + BOX_W + pad,
                       max(y for _, y in inside) + BOX_H + pad)
    width = max((x + BOX_W for x, _ in xy.values()), default=0) + MARGIN
    height = max((y + BOX_H for _, y in xy.values()), default=0) + MARGIN
    return Layout(nodes, edges, xy, clusters, (width, height))


def _prefixes(path: str) -> list[str]:
    parts = path.split(".")
    return [".".join(parts[:i]) for i in range(1, len(parts) + 1)]


def _edge_points(lay: Layout, src: str, dst: str) -> tuple[float, float, float, float]:
    (x0, y0), (x1, y1) = lay.xy[src], lay.xy[dst]
    return x0 + BOX_W, y0 + BOX_H / 2, x1, y1 + BOX_H / 2


def plain_svg(diagram: Diagram, depth: int | None = None) -> str:
    """The plain layout as an SVG document (no Graphviz needed)."""
    lay = layout(diagram, depth)
    w, h = lay.size
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{w:.0f}" height="{h:.0f}" '
           f'viewBox="0 0 {w:.0f} {h:.0f}" font-family="Helvetica, Arial, sans-serif">',
           '<defs><marker id="arrow" viewBox="0 0 10 10" refX="10" refY="5" markerWidth="7" '
           'markerHeight="7" orient="auto-start-reverse"><path d="M0,0 L10,5 L0,10 z" '
           'fill="#4a5568"/></marker></defs>', f"<title>{html.escape(diagram.name)}</title>"]
    for p, (x0, y0, x1, y1) in lay.clusters.items():
        out.append(f'<rect x="{x0:.0f}" y="{y0:.0f}" width="{x1 - x0:.0f}" '
                   f'height="{y1 - y0:.0f}" rx="8" fill="#f5f7fb" stroke="#8a94a6"/>'
                   f'<text x="{x0 + 6:.0f}" y="{y0 + 13:.0f}" font-size="11" '
                   f'fill="#5f6b7c">{html.escape(p)}</text>')
    for src, dst, label in lay.edges:
        x0, y0, x1, y1 = _edge_points(lay, src, dst)
        if x1 > x0:
            d = f"M{x0:.0f},{y0:.0f} C{(x0 + x1) / 2:.0f},{y0:.0f} {(x0 + x1) / 2:.0f},{y1:.0f} "
        else:  # feedback: loop under the boxes
            low = max(y0, y1) + BOX_H / 2 + GAP_Y / 2
            d = f"M{x0:.0f},{y0:.0f} C{x0 + GAP_X:.0f},{low:.0f} {x1 - GAP_X:.0f},{low:.0f} "
        out.append(f'<path d="{d}{x1:.0f},{y1:.0f}" fill="none" stroke="#4a5568" '
                   f'marker-end="url(#arrow)"><title>{html.escape(label)}</title></path>')
    for n in lay.nodes:
        x, y = lay.xy[n.key]
        rx = BOX_H / 2 if n.kind in ("input", "output") else 6
        dash = ' stroke-dasharray="5,3"' if n.kind == "sampled" else ""
        out.append(f'<rect x="{x:.0f}" y="{y:.0f}" width="{BOX_W}" height="{BOX_H}" '
                   f'rx="{rx:.0f}" fill="white" stroke="#1d2330"{dash}/>')
        for i, line in enumerate(n.label):
            ty = y + BOX_H / 2 + (i - (len(n.label) - 1) / 2) * 13 + 4
            weight = ' font-weight="bold"' if i == 0 else ""
            out.append(f'<text x="{x + BOX_W / 2:.0f}" y="{ty:.0f}" font-size="11" '
                       f'text-anchor="middle"{weight}>{html.escape(line)}</text>')
    out.append("</svg>")
    return "\n".join(out) + "\n"


def _plain_png(diagram: Diagram, path: Path, depth: int | None) -> None:
    """The plain layout drawn with matplotlib (imported here: a required dependency whose
    import is slow, which most uses of this module never need)."""
    figure = importlib.import_module("matplotlib.figure")
    patches = importlib.import_module("matplotlib.patches")
    lay = layout(diagram, depth)
    w, h = lay.size
    fig = figure.Figure(figsize=(w / DPI, h / DPI), dpi=DPI)
    ax = fig.add_axes((0, 0, 1, 1), xlim=(0, w), ylim=(h, 0))
    ax.axis("off")
    for p, (x0, y0, x1, y1) in lay.clusters.items():
        ax.add_patch(patches.FancyBboxPatch((x0, y0), x1 - x0, y1 - y0,
                                            "round,pad=0,rounding_size=8", fc="#f5f7fb",
                                            ec="#8a94a6"))
        ax.text(x0 + 6, y0 + 13, p, fontsize=8, color="#5f6b7c")
    for src, dst, _ in lay.edges:
        x0, y0, x1, y1 = _edge_points(lay, src, dst)
        style = "arc3,rad=0" if x1 > x0 else "arc3,rad=-0.3"  # feedback: under the boxes
        ax.add_patch(patches.FancyArrowPatch((x0, y0), (x1, y1), connectionstyle=style,
                                             arrowstyle="-|>", mutation_scale=10,
                                             color="#4a5568"))
    for n in lay.nodes:
        x, y = lay.xy[n.key]
        rounding = BOX_H / 2 if n.kind in ("input", "output") else 6
        ax.add_patch(patches.FancyBboxPatch((x, y), BOX_W, BOX_H,
                                            f"round,pad=0,rounding_size={rounding:g}", fc="white",
                                            ec="#1d2330",
                                            ls="--" if n.kind == "sampled" else "-"))
        ax.text(x + BOX_W / 2, y + BOX_H / 2, "\n".join(n.label), ha="center", va="center",
                fontsize=8)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=DPI)


def svg(diagram: Diagram, depth: int | None = None) -> str:
    """SVG text of the diagram: Graphviz's where ``dot`` is installed, else the plain layout."""
    dot = shutil.which("dot")
    if dot:
        run = subprocess.run([dot, "-Tsvg"], input=to_dot(diagram, depth), capture_output=True,
                             text=True, timeout=60, check=False)
        if run.returncode == 0 and "<svg" in run.stdout:  # inline: no XML prolog
            return run.stdout[run.stdout.index("<svg"):]
    return plain_svg(diagram, depth)


def draw(diagram: Diagram, path: str | Path, engine: str = "auto",
         depth: int | None = None) -> Path:
    """Write the picture to ``path`` (``.svg`` or ``.png``); ``engine`` is ``"auto"`` (Graphviz
    where installed), ``"graphviz"`` or ``"plain"``; ``depth`` as in :func:`graph`."""
    path = Path(path)
    fmt = path.suffix.lower().lstrip(".")
    if fmt not in FORMATS:
        raise DiagramError(f"draw: {str(path)!r} has suffix {path.suffix!r}; allowed: "
                           f"{', '.join('.' + f for f in FORMATS)}")
    if engine not in ("auto", "graphviz", "plain"):
        raise DiagramError(f"draw: engine {engine!r} unknown; allowed: auto, graphviz, plain")
    dot = shutil.which("dot") if engine != "plain" else None
    if engine == "graphviz" and not dot:
        raise DiagramError("draw: engine 'graphviz' needs Graphviz's dot on PATH "
                           "(e.g. apt-get install graphviz); engine 'plain' needs nothing")
    if dot:
        run = subprocess.run([dot, f"-T{fmt}"], input=to_dot(diagram, depth).encode(),
                             capture_output=True, timeout=60, check=False)
        if run.returncode != 0:
            raise DiagramError(f"draw: dot failed: {run.stderr.decode(errors='replace')[:300]}")
        with atomic_path(path) as tmp:
            tmp.write_bytes(run.stdout)
    elif fmt == "svg":
        with atomic_path(path) as tmp:
            tmp.write_text(plain_svg(diagram, depth))
    else:
        _plain_png(diagram, path, depth)
    return path
