"""YAML text read strictly: undecodable bytes, syntax errors and duplicate keys are refused
with the file name and the line, before any loader resolves them silently.

PyYAML (and so ``pydrake.common.yaml``) keeps the last of two equal keys of a mapping without
a word, and its error messages do not name the file. :func:`read_yaml_file` and
:func:`check_yaml_text` raise :class:`YamlTextError` instead; the rig and scenario loaders turn
it into their own error type.
"""

import os

import yaml

__all__ = ["YamlTextError", "read_yaml_file", "check_yaml_text"]


class YamlTextError(ValueError):
    """A YAML text that cannot be read as written; the message names the file and line."""


def read_yaml_file(path, where: str) -> str:
    """The text of the YAML file ``path`` (UTF-8), checked by :func:`check_yaml_text`."""
    try:
        with open(path, "rb") as f:
            raw = f.read()
    except OSError as e:
        raise YamlTextError(f"{where}: cannot read {os.fspath(path)}: {e.strerror}") from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        line = raw[: e.start].count(b"\n") + 1
        raise YamlTextError(f"{where}, line {line}: byte 0x{raw[e.start]:02x} is not UTF-8 "
                            f"text; save the file as UTF-8") from None
    check_yaml_text(text, where)
    return text


def check_yaml_text(text: str, where: str) -> None:
    """Raise :class:`YamlTextError` when ``text`` is not valid YAML or a mapping in it has a
    key twice (tags are not resolved here: ``!PdConfig {}`` is fine)."""
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.MarkedYAMLError as e:
        mark = e.problem_mark or e.context_mark
        line = f", line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = " ".join(str(e.problem or e.context or e).split())
        raise YamlTextError(f"{where}{line}: not valid YAML: {problem}") from None
    except yaml.YAMLError as e:
        raise YamlTextError(f"{where}: not valid YAML: {' '.join(str(e).split())}") from None
    _check_node(node, where, "")


def _check_node(node, where, path):
    if isinstance(node, yaml.MappingNode):
        seen = {}
        for key, value in node.value:
            name = key.value if isinstance(key, yaml.ScalarNode) else None
            if name is not None:
                if name in seen:
                    field = f"{path}.{name}" if path else name
                    raise YamlTextError(
                        f"{where}, line {key.start_mark.line + 1}: the key {field!r} is given "
                        f"twice (first on line {seen[name] + 1}); keep one of them")
                seen[name] = key.start_mark.line
            _check_node(value, where, f"{path}.{name}" if path and name else (name or path))
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            _check_node(item, where, f"{path}[{i}]")
