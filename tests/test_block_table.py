"""The README's table of blocks is read from the blocks (cdpr_drake.view.block_table)."""

import os
import re

import pytest

import cdpr_drake as cd
from cdpr_drake.view.block_table import (
    TABLE_END, TABLE_START, block_rows, render_block_table, update_readme_block_table)

README = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "README.md")


@pytest.fixture(scope="module")
def rows():
    return {row["name"]: row for row in block_rows()}


def _names(ports, optional=None):
    return [re.match(r"`(\w+)`", text).group(1) for text, opt in ports
            if optional is None or opt == optional]


def _readme_rows():
    with open(README, encoding="utf-8") as f:
        text = f.read()
    table = text.split(TABLE_START, 1)[1].split(TABLE_END, 1)[0]
    return [line for line in table.splitlines() if line.startswith("| `")]


def test_the_readme_block_table_is_the_blocks_ports(rows):
    expected = [line for line in render_block_table(list(rows.values())).splitlines()
                if line.startswith("| `")]
    readme = _readme_rows()
    missing = sorted(set(expected) - set(readme))
    stale = sorted(set(readme) - set(expected))
    assert not missing and not stale, (
        "README.md's block table does not list the ports the blocks have.\nRows of the "
        "blocks not in the README:\n  " + "\n  ".join(missing) + "\nREADME rows no block "
        "has:\n  " + "\n  ".join(stale) + "\nRegenerate it with `make diagrams` (or `cdpr-drake "
        "diagrams --update-readme README.md`).")
    assert readme == expected       # and in the diagram's order


def test_the_table_names_every_port_a_block_declares_built_on_its_own(rows):
    """An independent route: each block constructed directly, every option on."""
    from cdpr_drake.systems.aircraft import AircraftPlant
    from cdpr_drake.systems.drives import DriveUnits
    from cdpr_drake.systems.wires import ElasticWires

    rig = cd.load_rig()

    def ports(system, kind):
        n = system.num_input_ports() if kind == "in" else system.num_output_ports()
        get = system.get_input_port if kind == "in" else system.get_output_port
        return [get(i).get_name() for i in range(n)]

    for name, system in (("ElasticWires", ElasticWires(rig, fault_input=True)),
                         ("DriveUnits", DriveUnits(rig, fault_inputs=True)),
                         ("AircraftPlant", AircraftPlant(rig))):
        assert _names(rows[name]["inputs"]) == ports(system, "in"), name
        assert _names(rows[name]["outputs"]) == ports(system, "out"), name
    # The ports that a hand-written table leaves out.
    assert "wire_forces" in _names(rows["ElasticWires"]["outputs"], optional=False)
    assert _names(rows["ElasticWires"]["inputs"], optional=True) == ["wire_broken"]
    assert "continuous_state" in _names(rows["DriveUnits"]["outputs"], optional=False)
    assert _names(rows["DriveUnits"]["inputs"], optional=True) == ["motor_free", "reel_locked"]
    assert "acceleration" in _names(rows["AircraftPlant"]["outputs"], optional=False)
    assert _names(rows["WindLoad"]["inputs"], optional=True) == ["turbulence_noise"]
    assert set(_names(rows["TensionOptimizer"]["inputs"], optional=True)) == {
        "wind_estimate", "wire_broken"}
    assert rows["DriveUnits"]["state"] == "continuous 3m"
    assert rows["AircraftPlant"]["state"] == "continuous 13"
    assert rows["PdFeedforwardController"]["state"] == "none or discrete, every 0.001 s"


def test_update_writes_between_the_markers_and_names_them_when_missing(tmp_path, rows):
    table = render_block_table(list(rows.values()))
    readme = tmp_path / "README.md"
    readme.write_text(f"# x\n\nbefore\n{TABLE_START}\nold\n{TABLE_END}\nafter\n")
    assert update_readme_block_table(readme, table) is True
    text = readme.read_text()
    assert text.startswith("# x\n\nbefore\n") and text.endswith(f"{TABLE_END}\nafter\n")
    assert "old" not in text and "| `ElasticWires` |" in text
    assert update_readme_block_table(readme, table) is False
    readme.write_text("# no table here\n")
    with pytest.raises(ValueError, match="block-table:start"):
        update_readme_block_table(readme, table)
