"""Block diagrams of scenarios as Graphviz files: ``cdpr-drake diagrams`` (or ``make diagrams``).

:func:`diagram_dot` draws the diagram :func:`cdpr_drake.sim.diagram.build_diagram` makes of a
scenario (no logger): one box per block inside its part ("control", "rig"), titled by the
block's name and its short class name, with the scenario's config of that block underneath
(``tension: StiffnessCriterion (weights=(0.3, 0.3, 0.4), normalization=elastic)``), so two
scenarios that differ in a block draw differently. Each arrow is one connection, labelled
with the input port it feeds; the connections between the parts are drawn from
block to block. The layout runs top to bottom, the control part above the rig part,
with wrapped text: about as wide as tall.

The text depends on the scenario only (no process-wide ids, sorted where Drake's order is a
hash map's), so the committed files in ``diagrams/`` are compared with what the code builds
today (tests/test_diagram.py). SVG needs Graphviz's ``dot``; without it the ``.dot`` files
are written and :func:`write_diagrams` says so.
"""

import dataclasses
import html
import os
import re
import shutil
import subprocess
import textwrap

from cdpr_drake.sim.diagram import build_diagram
from cdpr_drake.scenario.scenario import MinTensionCriterion, PdConfig, load_scenario
from cdpr_drake.scenario.scenario import Scenario

__all__ = ["EXAMPLE_DIAGRAMS", "LABEL_WIDTH", "short_class_name", "describe_config",
           "block_details", "edge_label", "diagram_dot", "write_diagrams",
           "SVG_NEEDS_GRAPHVIZ"]

#: Characters per line of a block's wrapped text.
LABEL_WIDTH = 40

SVG_NEEDS_GRAPHVIZ = ("SVG needs Graphviz's `dot` (apt-get install graphviz); wrote the .dot "
                      "files only")

_PART_COLORS = {"control": "#eef4ff", "rig": "#f3f3ee"}


def _paper():
    return load_scenario()


def _min_tension():
    s = load_scenario()
    s.tension.criterion = MinTensionCriterion()
    s.name = "paper_section6_min_tension"
    return s


def _pd_only():
    s = load_scenario()
    s.controller = PdConfig()
    s.name = "paper_section6_pd_only"
    return s


#: file stem -> scenario factory: what ``cdpr-drake diagrams`` draws without a SCENARIO.
EXAMPLE_DIAGRAMS = {
    "wind_tunnel_stiffness": _paper,
    "wind_tunnel_min_tension": _min_tension,
    "wind_tunnel_pd_only": _pd_only,
}


def short_class_name(system) -> str:
    """The class name of ``system`` without its module or template suffix: ``TensionOptimizer``,
    not ``cdpr_drake.systems.tension_optimizer.TensionOptimizer_[float]``."""
    return re.sub(r"_(\[.*\]|𝓣.*𝓤)$", "", type(system).__name__)


def _number(x) -> str:
    return f"{x:.4g}" if isinstance(x, float) else str(x)


def _value(value) -> str:
    """Compact text of a config value: numbers to 4 digits, runs of equal list entries as
    ``5.5×6``, nested lists recursively."""
    if isinstance(value, (list, tuple)):
        items, k = [], 0
        while k < len(value):
            n = 1
            while k + n < len(value) and value[k + n] == value[k]:
                n += 1
            items.append(_value(value[k]) + (f"×{n}" if n > 2 else ""))
            if n <= 2:
                items.extend(_value(value[k]) for _ in range(n - 1))
            k += n
        return "(" + ", ".join(items) + ")"
    if isinstance(value, bool) or value is None:
        return str(value).lower()
    if isinstance(value, (int, float)):
        return _number(value)
    return str(value)


def describe_config(config, always: int = 3, at_most: int = 8) -> str:
    """``Tag (field=value, ...)`` of a block config dataclass: its first ``always`` fields and
    every field that differs from the class's default, at most ``at_most`` in all (then
    ``+k more at their defaults``); None and empty values are left out, nested dataclasses
    are written ``name.field=value``."""
    def fields(obj, default, prefix=""):
        out = []
        for f in dataclasses.fields(obj):
            value = getattr(obj, f.name)
            base = getattr(default, f.name, None) if default is not None else None
            if value is None or (isinstance(value, (list, tuple)) and not value):
                continue
            if dataclasses.is_dataclass(value):
                out.extend(fields(value, base, f"{prefix}{f.name}."))
            else:
                out.append((f"{prefix}{f.name}={_value(value)}", value != base))
        return out

    name = type(config).__name__
    if not dataclasses.is_dataclass(config):
        return name
    try:
        default = type(config)()
    except TypeError:
        default = None
    items = fields(config, default)
    shown = [text for k, (text, changed) in enumerate(items) if k < always or changed]
    rest = len(items) - len(shown)
    if len(shown) > at_most:
        rest += len(shown) - at_most
        shown = shown[:at_most]
    if rest:
        shown.append(f"+{rest} more at their defaults")
    return f"{name} ({', '.join(shown)})" if shown else name


def block_details(name, scenario, rig) -> list:
    """The lines under block ``name``'s title: the scenario's config of that block."""
    m = rig.num_wires
    tension = scenario.tension
    details = {
        "desired_trajectory": [f"trajectory: {describe_config(scenario.trajectory)}"],
        "tension_optimizer": [
            f"tension: {describe_config(tension.criterion)}",
            f"every {tension.period:g} s, bound margin {tension.bound_margin:g} N, "
            f"infeasible: {tension.infeasible_policy}"
            + (", with the wind estimate" if tension.include_wind_estimate else "")],
        "joint_reference": [f"inverse kinematics every {scenario.reference_period:g} s"
                            if scenario.reference_period > 0 else
                            "inverse kinematics at every integrator stage"],
        "controller": [f"controller: {describe_config(scenario.controller)}"],
        "wind": [f"wind: {describe_config(scenario.wind)}"],
        "aircraft": [f"rig {rig.name}: {rig.mass:.4g} kg, 6 DOF"],
        "wires": [f"{m} elastic wires, EA {_value(sorted(set(rig.ea.tolist())))} N, "
                  f"t in [{min(rig.t_min):g}, {max(rig.t_max):g}] N"],
        "drives": [f"{m} drives, torque in [{min(rig.tau_min):g}, {max(rig.tau_max):g}] N m"],
    }
    return details.get(name, [])


def _wrap(text) -> list:
    return textwrap.wrap(text, LABEL_WIDTH, break_on_hyphens=False) or [""]


def _node_label(name, system, lines, color) -> str:
    rows = [f'<TR><TD BGCOLOR="{color}"><B>{html.escape(name)}</B><BR/>'
            f'<FONT POINT-SIZE="10">{html.escape(short_class_name(system))}</FONT></TD></TR>']
    for line in lines:
        text = '<BR ALIGN="LEFT"/>'.join(html.escape(w) for w in _wrap(line))
        rows.append(f'<TR><TD ALIGN="LEFT" BALIGN="LEFT"><FONT POINT-SIZE="10">{text}'
                    f'</FONT></TD></TR>')
    return ('<<TABLE BORDER="0" CELLBORDER="1" CELLSPACING="0" CELLPADDING="4">'
            + "".join(rows) + "</TABLE>>")


def _leaves(part):
    """The systems inside a part (the part itself when it is not a Diagram)."""
    from pydrake.systems.framework import Diagram

    return list(part.GetSystems()) if isinstance(part, Diagram) else [part]


def _inner_output(part, index):
    """(system, output port) inside ``part`` behind its output port ``index``."""
    from pydrake.systems.framework import Diagram

    if not isinstance(part, Diagram):
        return part, part.get_output_port(index)
    system, inner = part.get_output_port_locator(part.get_output_port(index).get_index())
    return system, system.get_output_port(inner)


def _inner_inputs(part, index):
    from pydrake.systems.framework import Diagram

    if not isinstance(part, Diagram):
        return [(part, part.get_input_port(index))]
    return [(system, system.get_input_port(inner)) for system, inner in
            part.GetInputPortLocators(part.get_input_port(index).get_index())]


#: Input port names Drake's primitives number instead of naming (Demultiplexer's ``u0``).
_NUMBERED_PORT = re.compile(r"u\d+")


def edge_label(src_port, dst_port) -> str:
    """The signal's name on an edge: the input port's name, or the output port's when the
    input is a primitive's numbered port (the ``u0`` of a Demultiplexer)."""
    name = dst_port.get_name()
    return src_port.get_name() if _NUMBERED_PORT.fullmatch(name) else name


def diagram_dot(scenario, rig=None) -> str:
    """The Graphviz text of ``build_diagram(scenario)`` (no logger), see the module docstring."""
    built = build_diagram(scenario, rig=rig, log=False)
    rig = built.rig
    top = built.diagram
    parts = {name: built.systems[name] for name in ("control", "rig")}
    ids, lines = {}, []
    for part_name, part in parts.items():
        for system in sorted(_leaves(part), key=lambda s: s.get_name()):
            ids[id(system)] = f"{part_name}__{system.get_name()}"

    edges = set()

    def edge(src_system, src_port, dst_system, dst_port):
        edges.add((ids[id(src_system)], ids[id(dst_system)], edge_label(src_port, dst_port)))

    from pydrake.systems.framework import Diagram

    for part in parts.values():
        if isinstance(part, Diagram):
            for (dst, index), (src, out) in part.connection_map().items():
                edge(src, src.get_output_port(out), dst, dst.get_input_port(index))
    by_id = {id(p): p for p in parts.values()}
    for (dst_part, in_index), (src_part, out_index) in top.connection_map().items():
        if id(dst_part) not in by_id or id(src_part) not in by_id:
            continue
        src, src_port = _inner_output(src_part, out_index)
        for dst, port in _inner_inputs(dst_part, in_index):
            edge(src, src_port, dst, port)

    title = f"{scenario.name}: the closed loop of cd.build_diagram (rig {rig.name})"
    lines += ["digraph wind_tunnel {",
              "graph [rankdir=TB, newrank=true, nodesep=0.35, ranksep=0.5, fontname=Helvetica, "
              f'fontsize=14, labelloc=t, label="{html.escape(title)}"];',
              "node [shape=plain, fontname=Helvetica, fontsize=11];",
              "edge [fontname=Helvetica, fontsize=9, color=\"#555555\"];"]
    for part_name, part in parts.items():
        color = _PART_COLORS[part_name]
        lines += [f"subgraph cluster_{part_name} {{",
                  f'label=<<B>{part_name}</B> <FONT POINT-SIZE="10">'
                  f'({html.escape(short_class_name(part))})</FONT>>;',
                  f'style=filled; color="#999999"; fillcolor="{color}";']
        for system in sorted(_leaves(part), key=lambda s: s.get_name()):
            name = system.get_name()
            label = _node_label(name, system, block_details(name, scenario, rig), "white")
            lines.append(f"{ids[id(system)]} [label={label}];")
        lines.append("}")
    for src, dst, label in sorted(edges):
        lines.append(f'{src} -> {dst} [label="{html.escape(label)}"];')
    lines.append("}")
    return "\n".join(lines) + "\n"


def _svg(dot_exe, dot_path):
    svg_path = os.path.splitext(dot_path)[0] + ".svg"
    subprocess.run([dot_exe, "-Tsvg", dot_path, "-o", svg_path], check=True)
    return svg_path


def _stem(scenario, source) -> str:
    """A file's stem, a shipped scenario's name as given, a Scenario's ``name``."""
    if source is None:
        stem = scenario.name
    else:
        source = os.fspath(source)
        stem = os.path.splitext(os.path.basename(source))[0] if os.path.isfile(source) else source
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", stem) or "scenario"


def write_diagrams(folder="diagrams", scenarios=None, svg=True, echo=None) -> list:
    """Write ``<name>.dot`` (and ``<name>.svg`` when ``svg`` and Graphviz's ``dot`` is on
    PATH) into ``folder``; returns the paths written.

    ``scenarios``: scenario file paths or shipped names (their plugins imported), or
    Scenario objects, each drawn under its file stem or its ``name``; None draws
    :data:`EXAMPLE_DIAGRAMS`. ``echo``: where the one line that SVG needs Graphviz goes
    when ``dot`` is missing (None: nowhere)."""
    os.makedirs(folder, exist_ok=True)
    if scenarios is None:
        items = [(name, make()) for name, make in EXAMPLE_DIAGRAMS.items()]
    else:
        items = []
        for entry in scenarios:
            scenario = entry if isinstance(entry, Scenario) else load_scenario(entry)
            items.append((_stem(scenario, None if isinstance(entry, Scenario) else entry),
                          scenario))
        stems = [stem for stem, _ in items]
        if len(set(stems)) < len(stems):
            raise ValueError(f"two scenarios would write the same file: {stems}; give the "
                             f"scenarios different file names or names")
    dot_exe = shutil.which("dot") if svg else None
    written = []
    for stem, scenario in items:
        path = os.path.join(folder, f"{stem}.dot")
        with open(path, "w") as f:
            f.write(diagram_dot(scenario))
        written.append(path)
        if dot_exe:
            written.append(_svg(dot_exe, path))
    if svg and dot_exe is None and echo is not None:
        echo(SVG_NEEDS_GRAPHVIZ)
    return written
