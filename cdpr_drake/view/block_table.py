"""The README's table of blocks, read from the blocks themselves.

:func:`block_rows` builds the closed loop twice, once with the paper's scenario and the
balance, once with every optional part switched on (:data:`FULL_OPTIONS`: faults of each
kind, turbulence, the wind estimate, the fault-aware optimiser, a sampled servo, the
accelerometer), and reads each ``cdpr_drake.systems`` block's input and output ports and its
state from the built systems. A port that only the second build has is optional and is
shown in brackets. Sizes are written in terms of the number of wires m (``2m`` for 16 on the
seed rig). :func:`render_block_table` is the Markdown the README holds between
:data:`TABLE_START` and :data:`TABLE_END`; ``cdpr-drake diagrams --update-readme README.md``
writes it there, and ``tests/test_block_table.py`` compares.
"""

from __future__ import annotations

import re

__all__ = ["TABLE_START", "TABLE_END", "PLAIN_OPTIONS", "FULL_OPTIONS", "PD_OPTIONS",
           "block_rows", "render_block_table", "update_readme_block_table"]

TABLE_START = "<!-- block-table:start -->"
TABLE_END = "<!-- block-table:end -->"

#: The paper's scenario with the balance in the loop (sensors and the load estimator).
PLAIN_OPTIONS = ("balance.enabled=true",)

#: Every optional port and state on: faults of each kind, turbulence, the wind estimate, the
#: fault-aware optimiser, a sampled servo and the accelerometer's acceleration.
FULL_OPTIONS = (
    "balance.enabled=true",
    "balance.estimator.acceleration=accelerometer",
    "wind.turbulence.std=[1.0, 1.0, 1.0]",
    "tension.include_wind_estimate=true",
    "tension.fault_aware=true",
    "controller.servo_period=0.001",
    "faults=[!WireBreak {wire: w1, time: 0.5}, !MotorFailure {drive: w3, time: 1.0, "
    "mode: locked}, !MotorFailure {drive: w4, time: 1.0, mode: free}, "
    "!EncoderFault {drive: w2, time: 0.1, bias: 0.01, noise_std: 1.0e-4}, "
    "!TensionSensorFault {wire: w2, time: 0.5, mode: offset, bias: 20.0}]",
)

#: The PD servo without feed-forward, continuous and sampled.
PD_OPTIONS = ("controller=!PdConfig {}",)
PD_SAMPLED_OPTIONS = ("controller=!PdConfig {servo_period: 0.001}",)

_TEMPLATE_SUFFIX = re.compile(r"_𝓣.*𝓤$")


def _size_text(size, m) -> str:
    """``size`` in terms of the number of wires m: ``m``, ``2m``, ``2m + 6``, or the number."""
    if size >= m and size % m == 0:
        k = size // m
        return "m" if k == 1 else f"{k}m"
    if size > m + 6 and (size - 6) % m == 0:
        return f"{(size - 6) // m}m + 6"
    return str(size)


def _port_text(port, m) -> str:
    from pydrake.systems.framework import PortDataType

    if port.get_data_type() == PortDataType.kVectorValued:
        return f"`{port.get_name()}` ({_size_text(port.size(), m)})"
    return f"`{port.get_name()}` (abstract)"


#: A periodic event this long [s] or longer happens once in any run: a switch at a time.
ONCE_PERIOD = 1e6


def _state_text(system, m) -> str:
    context = system.CreateDefaultContext()
    parts = []
    n = context.num_continuous_states()
    if n:
        parts.append(f"continuous {_size_text(n, m)}")
    if context.num_discrete_state_groups():
        periodic = system.GetUniquePeriodicDiscreteUpdateAttribute()
        if periodic is None:
            parts.append("discrete")
        elif periodic.period_sec() >= ONCE_PERIOD:
            parts.append("discrete, switched once")
        else:
            parts.append(f"discrete, every {periodic.period_sec():g} s")
    if context.num_abstract_states():
        parts.append("abstract")
    return "; ".join(parts) or "none"


def _leaf_blocks(diagram):
    """Every cdpr_drake.systems LeafSystem in ``diagram`` and its sub-diagrams, in order."""
    from pydrake.systems.framework import Diagram

    for system in diagram.GetSystems():
        if isinstance(system, Diagram):
            yield from _leaf_blocks(system)
        elif type(system).__module__.startswith("cdpr_drake.systems"):
            yield system


def _class_name(system) -> str:
    return _TEMPLATE_SUFFIX.sub("", type(system).__name__)


def _instances(overrides):
    """(class name, module, input texts, output texts, state text) of every block built."""
    from cdpr_drake.scenario.scenario import load_scenario
    from cdpr_drake.sim.diagram import build_diagram

    built = build_diagram(load_scenario(overrides=list(overrides)), log=False)
    m = built.rig.num_wires
    for system in _leaf_blocks(built.diagram):
        yield (_class_name(system), type(system).__module__,
               [_port_text(system.get_input_port(i), m) for i in range(system.num_input_ports())],
               [_port_text(system.get_output_port(i), m)
                for i in range(system.num_output_ports())],
               _state_text(system, m))


def block_rows() -> list:
    """One dict per block class, in the order the diagrams hold them: ``name``, ``module``,
    ``inputs`` and ``outputs`` (lists of ``(port text, optional)``: optional when some
    instance of the class lacks the port) and ``state`` (the states its instances have)."""
    rows = {}
    for options in (PLAIN_OPTIONS, FULL_OPTIONS, PD_OPTIONS, PD_SAMPLED_OPTIONS):
        for name, module, inputs, outputs, state in _instances(options):
            row = rows.setdefault(name, {"name": name, "module": module, "inputs": [],
                                         "outputs": [], "states": [], "instances": []})
            row["instances"].append({"inputs": set(inputs), "outputs": set(outputs)})
            for key, texts in (("inputs", inputs), ("outputs", outputs)):
                row[key] += [text for text in texts if text not in row[key]]
            if state not in row["states"]:
                row["states"].append(state)
    out = []
    for row in rows.values():
        instances = row.pop("instances")
        for key in ("inputs", "outputs"):
            row[key] = [(text, not all(text in i[key] for i in instances)) for text in row[key]]
        row["state"] = " or ".join(row.pop("states"))
        out.append(row)
    return out


def _ports_cell(ports) -> str:
    required = [text for text, optional in ports if not optional]
    optional = [text for text, optional in ports if optional]
    cell = ", ".join(required) or "—"
    if optional:
        cell += " [" + ("" if not required else ", ") + ", ".join(optional) + "]"
    return cell


def render_block_table(rows=None) -> str:
    """The Markdown table of the blocks (between the markers, markers excluded)."""
    rows = block_rows() if rows is None else rows
    lines = [
        "Read from the blocks by `cdpr-drake diagrams --update-readme README.md`. Sizes in "
        "terms of the number of wires m; a [bracketed] port exists only with the option that "
        "needs it (a fault, turbulence, the wind estimate, the fault-aware optimiser, the "
        "accelerometer), and a `FaultSwitch` has the one output of its fault's kind. Periods "
        "are the paper scenario's; a sampled servo runs at its `servo_period` (1 ms here).",
        "",
        "| block | module | inputs | outputs | state |",
        "|---|---|---|---|---|",
    ]
    for row in rows:
        module = row["module"].removeprefix("cdpr_drake.")
        lines.append(f"| `{row['name']}` | `{module}` | {_ports_cell(row['inputs'])} | "
                     f"{_ports_cell(row['outputs'])} | {row['state']} |")
    return "\n".join(lines)


def update_readme_block_table(readme, table=None) -> bool:
    """Write the block table between the markers of ``readme``; True when it changed.
    Raises ValueError naming the markers when the file lacks them."""
    with open(readme, encoding="utf-8") as f:
        text = f.read()
    if TABLE_START not in text or TABLE_END not in text:
        raise ValueError(f"{readme} has no block table: put the lines {TABLE_START} and "
                         f"{TABLE_END} where it goes")
    head, rest = text.split(TABLE_START, 1)
    _, tail = rest.split(TABLE_END, 1)
    table = render_block_table() if table is None else table
    new = f"{head}{TABLE_START}\n{table}\n{TABLE_END}{tail}"
    if new != text:
        with open(readme, "w", encoding="utf-8") as f:
            f.write(new)
    return new != text
