"""The service as one dataflow graph, from a validated configuration.

One node per configured process: a sensor's driver (its outputs from its spec) or a worker (its
inputs and outputs from its section's ``ports``); one edge per key from each output to each input
that reads it. These are the declarations the steps themselves are built from, so the graph is
the running system, not a second copy of its wiring. Nothing here builds a step: a graph is
cheap (no model loaded, no device opened), so the configuration checks, ``fusewatch graph``,
the dashboard and the in-process runner all use it.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from schemas import Message
from service.runtime.step import Input, Output

if TYPE_CHECKING:
    from service.config.models import FusewatchConfig


@dataclass(frozen=True)
class Node:
    """A process: its name, the configuration section it comes from, what it reads and writes."""

    name: str
    section: str  # "sensors.rgbd0", "workers.detect": where a problem with it is said to be
    kind: str  # the driver kind ("sim_rgbd", "seek_thermal") or "worker"
    enabled: bool
    inputs: tuple[Input, ...] = ()
    outputs: tuple[Output, ...] = ()
    group: str | None = None  # the operating-system process it shares ("sim"), when it shares one

    def writes(self, key: str) -> tuple[type[Message], ...]:
        return tuple(o.schema for o in self.outputs if o.key == key)


@dataclass(frozen=True)
class Edge:
    """Messages on ``key`` from ``producer`` to ``reader``, of the ``schemas`` both agree on."""

    key: str
    producer: str
    reader: str
    schemas: tuple[type[Message], ...]


@dataclass(frozen=True)
class Graph:
    nodes: tuple[Node, ...]  # enabled processes, upstream first (drivers, then workers in start order)
    disabled: tuple[Node, ...] = ()  # what a disabled process would read and write: said in the errors
    edges: tuple[Edge, ...] = field(default=())

    def producers(self, key: str) -> list[Node]:
        return [n for n in self.nodes if n.writes(key)]

    def readers(self, key: str) -> list[Node]:
        return [n for n in self.nodes if any(i.key == key for i in n.inputs)]

    def keys(self) -> list[str]:
        """Every key a process writes, in the order the nodes declare them."""
        return list(dict.fromkeys(o.key for n in self.nodes for o in n.outputs))

    def problems(self) -> list[str]:
        """What stops the graph from running as configured, one ``section: problem`` line each:
        an input nothing publishes (or publishes as another type), a key with two producers."""
        return _two_producers(self) + [line for n in self.nodes for i in n.inputs for line in _unfed(self, n, i)]

    def unread(self) -> list[tuple[Node, str]]:
        """Outputs no process of the robot reads: for subscribers (dashboards, fleets, recorders)."""
        return [(n, k) for n in self.nodes for k in dict.fromkeys(o.key for o in n.outputs) if not self.readers(k)]


def build_graph(cfg: FusewatchConfig) -> Graph:
    """The graph of ``cfg``'s processes, from the drivers' specs and the workers' sections."""
    groups = {m: g for g, members in cfg.process_groups().items() for m in members if members != [g]}
    nodes = [Node(s.name, f"sensors.{s.name}", s.kind, s.enabled, (), s.outputs(), groups.get(s.name))
             for s in cfg.sensors]
    for name, (place, section) in cfg.worker_sections().items():
        ports = section.ports(cfg)
        nodes.append(Node(name, place, "worker", section.enabled, ports.inputs, ports.outputs))
    on = tuple(n for n in nodes if n.enabled)
    edges = tuple(Edge(i.key, p.name, r.name, _agreed(p.writes(i.key), i.schemas))
                  for r in on for i in r.inputs for p in on if p.writes(i.key) and p is not r)
    return Graph(on, tuple(n for n in nodes if not n.enabled), edges)


def build_fleet_graph(cfg: FusewatchConfig) -> Graph:
    """The fleet's server (``[fleet]``, `fusewatch fleet`) as a graph: the robots it follows, as
    one node, what it reads of them and what it publishes, by full key (the robots' ``people``
    and the fleet's are not one key)."""
    from service import keys

    fs = cfg.fleet
    ports = fs.ports()
    inputs = tuple(replace(i, key=keys.key(fs.robots, i.key), robots=None) for i in ports.inputs)
    outputs = tuple(replace(o, key=keys.key(fs.name, o.key)) for o in ports.outputs)
    robots = Node("robots", "fleet.robots", fs.robots, True, (), tuple(Output(i.key, t) for i in inputs for t in i.schemas))
    fleet = Node(fs.name, "fleet", "worker", True, inputs, outputs)
    return Graph((robots, fleet), (), tuple(Edge(i.key, robots.name, fleet.name, i.schemas) for i in inputs))


def _agreed(written: tuple[type[Message], ...], accepted: tuple[type[Message], ...]) -> tuple[type[Message], ...]:
    return tuple(t for t in written if not accepted or t in accepted)


def _names(types: Iterable[type[Message]]) -> str:
    return " or ".join(t.__name__ for t in types)


def _unfed(g: Graph, reader: Node, inp: Input) -> list[str]:
    producers = [p for p in g.producers(inp.key) if p is not reader]
    where = f"{reader.section}.{inp.field}" if inp.field else reader.section
    if producers:
        written = tuple(t for p in producers for t in p.writes(inp.key))
        if _agreed(written, inp.schemas):
            return []
        return [f"{where}: reads {inp.key} as {_names(inp.schemas)}, but {producers[0].section} publishes "
                f"{_names(written)} there"]
    last = inp.key.rsplit("/", 1)[-1]
    namesake = next((n for n in g.nodes if n.name == last and n.kind != "worker"), None)
    if namesake is not None and inp.key.startswith("raw/"):
        theirs = namesake.outputs[0].key
        return [f"{where}: reads {inp.key}, but {last} is a {theirs.split('/')[1]} sensor (it publishes {theirs})"]
    if inp.optional:
        return []
    would = [n.section for n in g.disabled if n.writes(inp.key)]
    if would:
        return [f"{where}: reads {inp.key}, which only {' or '.join(would)} publishes, and it is disabled "
                f"(enable it, or {'change' if inp.field else 'disable'} {where})"]
    return [f"{where}: reads {inp.key}, which no enabled process publishes"]


def _two_producers(g: Graph) -> list[str]:
    out = []
    for key in g.keys():
        first, *others = g.producers(key)
        out += [f"{n.section}: publishes {key}, which {first.section} publishes too (a key has one producer)"
                for n in others]
    return out


# ---- drawing ---------------------------------------------------------------------------------

FORMATS = ("text", "mermaid", "dot", "json")


def render(g: Graph, fmt: str) -> str:
    """The graph as text (one line per edge), mermaid (for the README), dot (Graphviz) or json."""
    return {"text": to_text, "mermaid": to_mermaid, "dot": to_dot, "json": to_json}[fmt](g)


def _label(n: Node) -> str:
    return n.name if n.kind == "worker" else f"{n.name} ({n.kind})"


def to_text(g: Graph) -> str:
    lines = []
    for n in g.nodes:
        lines.append(f"{_label(n)}" + (f"  [in process {n.group}]" if n.group else ""))
        for i in n.inputs:
            src = ", ".join(e.producer for e in g.edges if e.reader == n.name and e.key == i.key) or "nothing"
            lines.append(f"  <- {i.key} ({_names(i.schemas) or 'any'}) from {src}")
        for key in dict.fromkeys(o.key for o in n.outputs):
            dst = ", ".join(e.reader for e in g.edges if e.producer == n.name and e.key == key) or "subscribers"
            lines.append(f"  -> {key} ({_names(n.writes(key))}) to {dst}")
    return "\n".join(lines)


def _id(name: str) -> str:
    return "n_" + "".join(c if c.isalnum() else "_" for c in name)


def to_mermaid(g: Graph) -> str:
    lines = ["flowchart LR"]
    groups: dict[str | None, list[Node]] = {}
    for n in g.nodes:
        groups.setdefault(n.group, []).append(n)
    for group, members in groups.items():
        indent = "    " if group is None else "        "
        if group is not None:
            lines.append(f"    subgraph {_id(group)} [\"{group} (one process)\"]")
        lines += [f"{indent}{_id(n.name)}[\"{_label(n)}\"]" for n in members]
        if group is not None:
            lines.append("    end")
    for e in _merged_edges(g):
        lines.append(f"    {_id(e[0])} -->|\"{e[2]}\"| {_id(e[1])}")
    for n, key in g.unread():
        out = _id(f"out {key}")
        lines.append(f"    {out}([\"{key}\"])")
        lines.append(f"    {_id(n.name)} --> {out}")
    return "\n".join(lines)


def _merged_edges(g: Graph) -> list[tuple[str, str, str]]:
    return list(dict.fromkeys((e.producer, e.reader, e.key) for e in g.edges))


def to_dot(g: Graph) -> str:
    lines = ["digraph fusewatch {", "  rankdir=LR;"]
    lines += [f"  {_id(n.name)} [label=\"{_label(n)}\", shape={'box' if n.kind == 'worker' else 'ellipse'}];"
              for n in g.nodes]
    lines += [f"  {_id(p)} -> {_id(r)} [label=\"{k}\"];" for p, r, k in _merged_edges(g)]
    for n, key in g.unread():
        lines.append(f"  {_id('out ' + key)} [label=\"{key}\", shape=plaintext];")
        lines.append(f"  {_id(n.name)} -> {_id('out ' + key)};")
    lines.append("}")
    return "\n".join(lines)


def as_dict(g: Graph) -> dict[str, Any]:
    return {
        "nodes": [{"name": n.name, "section": n.section, "kind": n.kind, "group": n.group,
                   "inputs": [{"key": i.key, "schemas": [t.__name__ for t in i.schemas], "source": i.source,
                               "optional": i.optional} for i in n.inputs],
                   "outputs": [{"key": o.key, "schema": o.schema.__name__} for o in n.outputs]} for n in g.nodes],
        "edges": [{"key": e.key, "producer": e.producer, "reader": e.reader,
                   "schemas": [t.__name__ for t in e.schemas]} for e in g.edges],
        "unread": [{"producer": n.name, "key": k} for n, k in g.unread()],
    }


def to_json(g: Graph) -> str:
    return json.dumps(as_dict(g), indent=2)


# ---- the README's graphs ----------------------------------------------------------------------

README_BEGIN = "<!-- graphs: written by `fusewatch graph --readme README.md` from the configurations -->"
README_END = "<!-- graphs end -->"


def readme_configs() -> dict[str, FusewatchConfig]:
    """What the README draws: the default run, and each rig in deploy/rigs, by name."""
    from service.config import load_config  # the configuration imports this module

    rigs = Path(__file__).resolve().parent.parent / "deploy" / "rigs"
    return {"default (`fusewatch run`)": load_config(None)} | {f"`{p.stem}`": load_config(p)
                                                               for p in sorted(rigs.glob("*.toml"))}


def readme_graphs(configs: dict[str, FusewatchConfig]) -> str:
    """Each configuration's graph as a mermaid block under its name, as the README shows them."""
    parts = []
    for name, cfg in configs.items():
        parts.append(f"**{name}**\n\n```mermaid\n{to_mermaid(build_graph(cfg))}\n```")
    return "\n\n".join(parts)


def with_graphs(text: str, graphs: str) -> str:
    """TEXT with the part between the README's graph markers replaced by GRAPHS."""
    start, end = text.index(README_BEGIN) + len(README_BEGIN), text.index(README_END)
    return f"{text[:start]}\n{graphs}\n{text[end:]}"
