"""Layering YAML documents onto typed dataclasses, as Drake's hardware_sim layers scenarios.

pydrake's ``yaml_load_typed(defaults=...)`` merges a document into a copy of the defaults: a
field the document does not name keeps its value. One exception matters here: a mapping for a
``Union`` field with no YAML tag is read into the Union's *first* member, replacing the current
value when that is another member (``_merge_yaml_dict_item_into_target``). So
``controller: {kp: [...]}`` on a scenario whose controller is a ``PdConfig`` would silently make
it a ``PdFeedforwardConfig``. :func:`keep_union_members` gives such untagged mappings the tag
of the current value first, so a layer changes the member only when it names a tag.

The functions work on untyped documents (what ``pydrake.common.yaml.yaml_load`` returns, with
tags as ``"_tag": "!Name"`` entries); :func:`dump_document` writes one back to YAML text, and
:func:`override_document` turns a ``key.path=value`` override into one.
"""

import dataclasses
import types
import typing
from typing import Union

import yaml
from pydrake.common.yaml import yaml_load

from cdpr_drake.model.yaml_text import YamlTextError, check_yaml_text

__all__ = ["keep_union_members", "require_mappings", "dump_document", "override_document",
           "find_bad_field", "OverrideError"]


class OverrideError(ValueError):
    """A ``key.path=value`` override that does not parse; the message names it."""


def _is_union(schema) -> bool:
    return typing.get_origin(schema) in (Union, types.UnionType)


def _members(schema) -> tuple:
    return tuple(a for a in typing.get_args(schema) if a is not type(None))


def _field_types(schema) -> dict:
    if dataclasses.is_dataclass(schema):
        return {f.name: f.type for f in dataclasses.fields(schema)}
    return {}


def keep_union_members(schema, node, current) -> None:
    """In place: every untagged mapping in ``node`` that fills a Union field gets the tag of
    that field's type in ``current`` (an instance of ``schema``), recursively.

    A mapping that names another member's tag is left alone (that member then starts from
    its own defaults, as in Drake)."""
    if not isinstance(node, dict) or current is None:
        return
    field_types = _field_types(schema)
    for key, value in node.items():
        sub_schema = field_types.get(key)
        if sub_schema is None or not isinstance(value, dict):
            continue
        sub_current = getattr(current, key, None)
        if _is_union(sub_schema):
            members = _members(sub_schema)
            if len(members) == 1:  # Optional[X]
                keep_union_members(members[0], value, sub_current)
                continue
            if "_tag" not in value and type(sub_current) in members:
                value["_tag"] = "!" + type(sub_current).__name__
            tag = value.get("_tag", "!")[1:]
            if type(sub_current).__name__ == tag:
                keep_union_members(type(sub_current), value, sub_current)
        elif dataclasses.is_dataclass(sub_schema):
            keep_union_members(sub_schema, value, sub_current)


def _is_structured(schema) -> bool:
    """A dataclass, or a Union of them (a block field): YAML must give it a mapping."""
    if _is_union(schema):
        members = _members(schema)
        return bool(members) and all(dataclasses.is_dataclass(m) for m in members)
    return dataclasses.is_dataclass(schema)


def require_mappings(schema, node, path="") -> None:
    """Raise ValueError naming the field when ``node`` gives a dataclass or block field
    something other than a mapping (pydrake would read ``wind: 12`` into the Union's first
    member's first field, or fail with a TypeError far from the YAML). ``null`` is accepted
    only where the field is Optional."""
    if not isinstance(node, dict):
        return
    field_types = _field_types(schema)
    for key, value in node.items():
        sub_schema = field_types.get(key)
        if sub_schema is None or key == "_tag":
            continue
        where = f"{path}.{key}" if path else key
        optional = _is_union(sub_schema) and type(None) in typing.get_args(sub_schema)
        if not _is_structured(sub_schema):
            continue
        if value is None and optional:
            continue
        if not isinstance(value, dict):
            members = _members(sub_schema) if _is_union(sub_schema) else (sub_schema,)
            tags = ", ".join(f"!{m.__name__}" for m in members)
            raise ValueError(f"{where} is {value!r}; give a mapping of its fields"
                             + (f", optionally tagged with one of {tags}" if len(members) > 1
                                else "") + f", e.g. {key}: {{...}}")
        if _is_union(sub_schema):
            tag = value.get("_tag", "!")[1:]
            match = [m for m in _members(sub_schema) if m.__name__ == tag]
            if match:
                require_mappings(match[0], value, where)
        else:
            require_mappings(sub_schema, value, where)


class _Dumper(yaml.SafeDumper):
    """Drake's layout (yaml_write_archive.cc): sequences of scalars on one line, mappings on
    several lines unless empty; ``_tag`` entries become YAML tags."""

    def represent_dict(self, data):
        if "_tag" in data:
            data = dict(data)
            tag = data.pop("_tag")
            return self.represent_mapping(tag, data)
        return super().represent_dict(data)

    def serialize_node(self, node, parent, index):
        if isinstance(node, yaml.MappingNode):
            node.flow_style = len(node.value) == 0
        return super().serialize_node(node, parent, index)


_Dumper.add_representer(dict, _Dumper.represent_dict)


def dump_document(document) -> str:
    """YAML text of an untyped document (keys in their order, tags written)."""
    return yaml.dump(document, Dumper=_Dumper, default_flow_style=None, sort_keys=False)


def override_document(item: str) -> dict:
    """``"a.b.c=VALUE"`` -> ``{"a": {"b": {"c": value}}}``, VALUE read as YAML (a number, a
    list ``[1, 2]``, a tagged mapping ``!PdConfig {kp: [...]}``, ...)."""
    if not isinstance(item, str) or "=" not in item:
        raise OverrideError(f"--set {item!r}: write key.path=value, e.g. --set wind.airspeed=20")
    path, text = item.split("=", 1)
    keys = path.strip().split(".")
    if not all(k.strip().isidentifier() for k in keys):
        raise OverrideError(f"--set {item!r}: {path.strip()!r} is not a dotted path of field "
                            f"names (e.g. tension.criterion.weights)")
    try:
        value = yaml_load(data=f"value: {text}")["value"] if text.strip() else None
    except Exception as e:  # noqa: BLE001 -- PyYAML's errors have no common base we can name
        raise OverrideError(f"--set {item!r}: the value {text!r} is not valid YAML: "
                            f"{' '.join(str(e).split())}") from None
    try:
        check_yaml_text(text, f"--set {item!r}")  # valid YAML: only a duplicate key is left
    except YamlTextError as e:
        raise OverrideError(str(e)) from None
    document = value
    for key in reversed(keys):
        document = {key.strip(): document}
    return document


def find_bad_field(schema, node, path=""):
    """Dotted path of the first value in ``node`` (an untyped document) that ``schema``
    rejects, or None (pydrake's loader does not always say which field failed)."""
    if _is_union(schema):
        options = _members(schema)
        if node is None and len(options) < len(typing.get_args(schema)):
            return None
        if isinstance(node, dict) and "_tag" in node:
            tag = node["_tag"].lstrip("!")
            match = [a for a in options if getattr(a, "__name__", None) == tag]
            if not match:
                return path or "<root>"
            node = {k: v for k, v in node.items() if k != "_tag"}
            return find_bad_field(match[0], node, path)
        return find_bad_field(options[0], node, path)
    if typing.get_origin(schema) in (list, typing.List):
        if not isinstance(node, list):
            return path
        (item,) = typing.get_args(schema) or (typing.Any,)
        for i, x in enumerate(node):
            bad = find_bad_field(item, x, f"{path}[{i}]")
            if bad:
                return bad
        return None
    if schema in (float, int):
        if isinstance(node, bool) or not isinstance(node, (int, float, str)):
            return path
        try:
            value = schema(node)
        except (TypeError, ValueError):
            return path
        return path if schema is int and isinstance(node, float) and value != node else None
    if schema is bool:
        return None if isinstance(node, bool) or node in ("true", "false") else path
    if schema is str:
        return None if isinstance(node, str) else path
    if dataclasses.is_dataclass(schema):
        field_types = typing.get_type_hints(schema)
    elif hasattr(schema, "__fields__"):
        field_types = {f.name: f.type for f in schema.__fields__}
    else:
        return None
    if not isinstance(node, dict):
        return path or "<root>"
    for key, value in node.items():
        if key == "_tag":
            continue
        sub = f"{path}.{key}" if path else key
        if key not in field_types:
            return sub
        bad = find_bad_field(field_types[key], value, sub)
        if bad:
            return bad
    return None
