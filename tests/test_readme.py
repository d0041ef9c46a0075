"""The README stays true: its Python example runs and its commands exist."""

import os
import re

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _readme():
    with open(os.path.join(REPO, "README.md")) as f:
        return f.read()


def test_readme_python_examples_run(capsys):
    blocks = re.findall(r"```python\n(.*?)```", _readme(), flags=re.S)
    assert blocks, "the README has no Python example"
    for code in blocks:
        exec(compile(code, "README.md", "exec"), {})
    out = capsys.readouterr().out
    assert "K_XX =" in out


def test_readme_yaml_example_is_a_valid_scenario():
    from cdpr_drake.scenario import MinTensionCriterion, PdConfig, scenario_from_yaml

    block = re.findall(r"```yaml\n(.*?)```", _readme(), flags=re.S)[0]
    s = scenario_from_yaml(block)
    assert isinstance(s.tension.criterion, MinTensionCriterion)
    assert isinstance(s.controller, PdConfig)
    assert s.simulator_config.integration_scheme == "runge_kutta5"
    assert not s.simulator_config.use_error_control


def test_the_two_commands_come_first_and_exist_in_the_makefile():
    text = _readme()
    first_block = re.findall(r"```sh\n(.*?)```", text, flags=re.S)[0]
    assert first_block.split("\n")[0].startswith("make run")
    assert first_block.split("\n")[1].startswith("make test")
    with open(os.path.join(REPO, "Makefile")) as f:
        makefile = f.read()
    for target in ("run", "test", "diagrams", "clean"):
        assert re.search(rf"^{target}:", makefile, flags=re.M), target
    with open(os.path.join(REPO, ".ci", "run")) as f:
        assert "make test" in f.read()
