"""The one YAML reader: every error names the file, for the rig, the scenario and the sweep."""

import pytest

from cdpr_drake.model.rig import RigError, load_rig
from cdpr_drake.model.yaml_text import YamlTextError, read_yaml_document, yaml_document
from cdpr_drake.scenario.scenario import ScenarioError, load_scenario
from cdpr_drake.studies.sweep import SweepError, load_sweep

BROKEN = {
    "syntax": (b"a: [1, 2\nb: 3\n", r"line \d+, column \d+: not valid YAML"),
    "duplicate key": (b"a:\n  x: 1\n  x: 2\n", r"line 3: the key 'a.x' is given twice"),
    "not UTF-8": (b"a: 1\nb: \xff\n", r"line 2: byte 0xff is not UTF-8"),
}


def test_the_document_keeps_tags_unresolved_and_an_empty_text_is_none():
    assert yaml_document("control: !PdConfig {kp: 2}\n", "f") == {
        "control": {"_tag": "!PdConfig", "kp": 2}}
    assert yaml_document("  \n", "f") is None


@pytest.mark.parametrize("case", sorted(BROKEN))
def test_each_error_names_the_file(tmp_path, case):
    raw, match = BROKEN[case]
    path = tmp_path / "broken.yaml"
    path.write_bytes(raw)
    with pytest.raises(YamlTextError, match="^the file 'broken.yaml'.*" + match):
        read_yaml_document(path, "the file 'broken.yaml'")
    for load, error in [(load_rig, RigError), (load_scenario, ScenarioError),
                        (load_sweep, SweepError)]:
        with pytest.raises(error, match=r"broken\.yaml'.*" + match):
            load(str(path))


def test_a_missing_file_is_named(tmp_path):
    with pytest.raises(YamlTextError, match="rig file: cannot read .*nothing.yaml"):
        read_yaml_document(tmp_path / "nothing.yaml", "rig file")
