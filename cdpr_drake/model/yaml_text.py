"""YAML text read strictly: undecodable bytes, syntax errors and duplicate keys are refused
with the file name and the line, before any loader resolves them silently.

PyYAML (and so ``pydrake.common.yaml``) keeps the last of two equal keys of a mapping without
a word, and its error messages do not name the file. :func:`yaml_document` (text) and
:func:`read_yaml_document` (a file) are the one reader of the rig, scenario and sweep files:
they raise :class:`YamlTextError` naming the file (``where``) and the line, and the loaders turn
it into their own error type. Tags stay unresolved (``{"_tag": "!PdConfig", ...}``, as
``pydrake.common.yaml.yaml_load`` gives them): the typed loaders resolve them. Aliases
(``*name``) that expand a document beyond :data:`MAX_EXPANDED_NODES` values (nested anchors, a
"billion laughs" file) are refused before any loader expands them.
"""

import os

import yaml
from pydrake.common.yaml import yaml_load

__all__ = ["YamlTextError", "MAX_EXPANDED_NODES", "read_yaml_file", "check_yaml_text",
           "is_empty_yaml", "yaml_document", "read_yaml_document", "shipped_yaml_files",
           "shipped_or_file", "utf8_text"]

#: The most nodes a YAML document may hold once its aliases are expanded: a rig or scenario
#: written out has a few thousand; nine anchors nested nine deep have 9^9.
MAX_EXPANDED_NODES = 100_000


def shipped_yaml_files(folder: str) -> dict:
    """``{stem: path}`` of the YAML files the package ships in ``cdpr_drake/data/<folder>``,
    sorted by name (the shipped scenarios, the shipped tunnel tests)."""
    from importlib import resources

    files = resources.files("cdpr_drake").joinpath("data", folder)
    return {os.path.splitext(p.name)[0]: os.fspath(p)
            for p in sorted(files.iterdir(), key=lambda p: p.name) if p.name.endswith(".yaml")}


def shipped_or_file(name_or_path, folder: str):
    """``name_or_path`` when it is a file, else the shipped YAML file of that stem in
    ``cdpr_drake/data/<folder>`` (:func:`shipped_yaml_files`), else None: the caller's error
    lists the shipped names."""
    path = os.fspath(name_or_path)
    if os.path.isfile(path):
        return path
    return shipped_yaml_files(folder).get(path)


def utf8_text(raw: bytes, where: str, fix: str) -> str:
    """``raw`` decoded as UTF-8 (a byte-order mark dropped); else :class:`YamlTextError`
    ``"<where>, line N: byte 0x.. is not UTF-8 text; <fix>"``."""
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        line = raw[: e.start].count(b"\n") + 1
        raise YamlTextError(f"{where}, line {line}: byte 0x{raw[e.start]:02x} is not UTF-8 "
                            f"text; {fix}") from None


class YamlTextError(ValueError):
    """A YAML text that cannot be read as written; the message names the file and line."""


def read_yaml_file(path, where: str) -> str:
    """The text of the YAML file ``path`` (UTF-8), checked by :func:`check_yaml_text` (see
    :func:`is_empty_yaml` for a file that holds nothing)."""
    try:
        with open(path, "rb") as f:
            raw = f.read()
    except OSError as e:
        raise YamlTextError(f"{where}: cannot read {os.fspath(path)}: {e.strerror}") from None
    text = utf8_text(raw, where, "save the file as UTF-8")
    check_yaml_text(text, where)
    return text


def is_empty_yaml(text: str) -> bool:
    """True when ``text`` (valid YAML) holds no value: empty, only comments, or ``null``/``~``."""
    node = yaml.compose(text, Loader=yaml.SafeLoader)
    return node is None or (isinstance(node, yaml.ScalarNode)
                            and node.tag == "tag:yaml.org,2002:null")


def yaml_document(text: str, where: str):
    """The untyped document of the YAML ``text`` (mappings, lists, scalars; ``None`` for a
    text that holds no value, :func:`is_empty_yaml`), checked first by
    :func:`check_yaml_text`; every error names ``where``."""
    check_yaml_text(text, where)
    if is_empty_yaml(text):
        return None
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
    """Raise :class:`YamlTextError` when ``text`` is not valid YAML, its aliases expand it
    beyond :data:`MAX_EXPANDED_NODES` nodes, or a mapping in it has a key twice (tags are not
    resolved here: ``!PdConfig {}`` is fine)."""
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.MarkedYAMLError as e:
        mark = e.problem_mark or e.context_mark
        line = f", line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = " ".join(str(e.problem or e.context or e).split())
        raise YamlTextError(f"{where}{line}: not valid YAML: {problem}") from None
    except yaml.YAMLError as e:
        raise YamlTextError(f"{where}: not valid YAML: {' '.join(str(e).split())}") from None
    except RecursionError:
        raise YamlTextError(f"{where}: its values are nested too deep to read; a rig or "
                            f"scenario nests a few levels") from None
    if node is None:
        return
    try:
        expanded = _expanded_size(node, {})
    except RecursionError:
        raise YamlTextError(f"{where}: its values are nested too deep to read; a rig or "
                            f"scenario nests a few levels") from None
    if expanded > MAX_EXPANDED_NODES:
        raise YamlTextError(
            f"{where}: its aliases (*name) expand it to {expanded:.3g} values, more than "
            f"{MAX_EXPANDED_NODES}; write the values out or nest fewer anchors (&name)")
    _check_node(node, where, "", set())


def _expanded_size(node, sizes) -> int:
    """The number of nodes under ``node`` with every alias expanded; an alias is the same
    node object as its anchor, so each distinct node is counted once (``sizes``, by id)."""
    known = sizes.get(id(node))
    if known is not None:
        return known
    sizes[id(node)] = 1  # an anchor inside itself (recursive YAML) counts once
    if isinstance(node, yaml.MappingNode):
        size = 1 + sum(_expanded_size(k, sizes) + _expanded_size(v, sizes)
                       for k, v in node.value)
    elif isinstance(node, yaml.SequenceNode):
        size = 1 + sum(_expanded_size(item, sizes) for item in node.value)
    else:
        size = 1
    sizes[id(node)] = size
    return size


def _check_node(node, where, path, checked):
    if id(node) in checked:  # an alias of a node already checked
        return
    checked.add(id(node))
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
            _check_node(value, where, f"{path}.{name}" if path and name else (name or path),
                        checked)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            _check_node(item, where, f"{path}[{i}]", checked)
