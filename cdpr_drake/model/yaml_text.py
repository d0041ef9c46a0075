"""YAML text read strictly: undecodable bytes, syntax errors and duplicate keys are refused
with the file name and the line, before any loader resolves them silently.

PyYAML (and so ``pydrake.common.yaml``) keeps the last of two equal keys of a mapping without
a word, and its error messages do not name the file. :func:`yaml_document` (text) and
:func:`read_yaml_document` (a file) are the one reader of the rig, scenario and sweep files:
they raise :class:`YamlTextError` naming the file (``where``) and the line, and the loaders turn
it into their own error type. Tags stay unresolved (``{"_tag": "!PdConfig", ...}``, as
``pydrake.common.yaml.yaml_load`` gives them): the typed loaders resolve them.
"""

import os

import yaml
from pydrake.common.yaml import yaml_load

__all__ = ["YamlTextError", "read_yaml_file", "check_yaml_text", "yaml_document",
           "read_yaml_document", "shipped_yaml_files"]


def shipped_yaml_files(folder: str) -> dict:
    """``{stem: path}`` of the YAML files the package ships in ``cdpr_drake/data/<folder>``,
    sorted by name (the shipped scenarios, the shipped tunnel tests)."""
    from importlib import resources

    files = resources.files("cdpr_drake").joinpath("data", folder)
    return {os.path.splitext(p.name)[0]: os.fspath(p)
            for p in sorted(files.iterdir(), key=lambda p: p.name) if p.name.endswith(".yaml")}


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


def yaml_document(text: str, where: str):
    """The untyped document of the YAML ``text`` (mappings, lists, scalars; ``None`` for an
    empty text), checked first by :func:`check_yaml_text`; every error names ``where``."""
    if not text.strip():
        return None
    check_yaml_text(text, where)
    try:
        return yaml_load(data=text)
    except Exception as e:  # noqa: BLE001 -- PyYAML's errors have no common base we can name
        raise YamlTextError(f"{where}: not valid YAML: {' '.join(str(e).split())}") from None


def read_yaml_document(path, where: str):
    """``(text, document)`` of the YAML file ``path``: :func:`read_yaml_file` then
    :func:`yaml_document`."""
    text = read_yaml_file(path, where)
    return text, yaml_document(text, where)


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
