"""Plugins: the user's Python files (or modules) that a scenario lists under ``plugins:``.

Importing a plugin runs its ``@cdpr_drake.register_block`` decorators, so the scenario's YAML
tags for the user's blocks load. An entry ending in ``.py`` or containing a path separator is
a file, relative to the scenario file's folder (or to the working directory for text that
has no file); any other entry is an importable module name. A scenario stores file entries as
absolute paths, so a saved ``scenario.yaml`` reloads the same blocks from any folder.

A file is imported once per process: again it returns the module already loaded from that
file (also when the user imported it by its own name first). It is imported under its stem
(``my_pid.py`` -> module ``my_pid``) when that name is free, so that ``import my_pid`` later
finds the same classes; otherwise under a private name derived from its path.
"""

import hashlib
import importlib
import importlib.util
import os
import sys
import traceback
from types import ModuleType
from typing import Iterable, Optional

__all__ = ["PluginError", "is_file_entry", "resolve_plugin", "import_plugin", "import_plugins",
           "plugin_module_name"]


class PluginError(ValueError):
    """A plugin that is missing or fails to import; the message names it and the scenario."""


def is_file_entry(entry: str) -> bool:
    return entry.endswith(".py") or "/" in entry or os.sep in entry


def resolve_plugin(entry: str, base_dir: Optional[str] = None) -> str:
    """The absolute path of a file entry (relative to ``base_dir``, default the working
    directory); a module name unchanged."""
    if not is_file_entry(entry):
        return entry
    path = os.path.expanduser(entry)
    if not os.path.isabs(path):
        path = os.path.join(base_dir or os.getcwd(), path)
    return os.path.normpath(os.path.abspath(path))


_BY_REALPATH: dict = {}


def _loaded_from(real: str) -> Optional[ModuleType]:
    module = _BY_REALPATH.get(real)
    if module is not None and sys.modules.get(module.__name__) is module:
        return module
    for module in list(sys.modules.values()):
        file = getattr(module, "__file__", None)
        if file and os.path.basename(file) == os.path.basename(real) and \
                os.path.realpath(file) == real:
            _BY_REALPATH[real] = module
            return module
    return None


def _module_name(real: str) -> str:
    stem = os.path.splitext(os.path.basename(real))[0]
    if stem.isidentifier() and stem not in sys.modules:
        try:
            spec = importlib.util.find_spec(stem)
        except (ImportError, ValueError):
            spec = None
        if spec is None or (spec.origin and os.path.realpath(spec.origin) == real):
            return stem
    digest = hashlib.sha1(real.encode()).hexdigest()[:10]
    return f"_cdpr_plugin_{''.join(c if c.isalnum() else '_' for c in stem)}_{digest}"


def plugin_module_name(entry: str) -> Optional[str]:
    """The name of the module a plugin entry is (a module name), or was imported as (a file;
    None when it has not been imported)."""
    if not is_file_entry(entry):
        return entry
    module = _loaded_from(os.path.realpath(entry))
    return None if module is None else module.__name__


def _failure_line(error: BaseException, real: str) -> str:
    frames = [f for f in traceback.extract_tb(error.__traceback__)
              if os.path.realpath(f.filename) == real]
    return f" (line {frames[-1].lineno})" if frames else ""


def import_plugin(entry: str, where: str = "scenario") -> ModuleType:
    """Import one resolved plugin entry (see :func:`resolve_plugin`); ``where`` names the
    scenario in errors."""
    if not is_file_entry(entry):
        try:
            return importlib.import_module(entry)
        except Exception as e:  # noqa: BLE001 -- any failure of the user's module is reported
            raise PluginError(f"{where}: plugin module {entry!r} failed to import: "
                              f"{type(e).__name__}: {e}; list an importable module name or a "
                              f"Python file (relative to the scenario file)") from e
    if not os.path.isfile(entry):
        raise PluginError(f"{where}: plugin file {entry!r} does not exist; list Python files "
                          f"relative to the scenario file (or absolute), or importable module "
                          f"names")
    real = os.path.realpath(entry)
    module = _loaded_from(real)
    if module is not None:
        return module
    name = _module_name(real)
    spec = importlib.util.spec_from_file_location(name, real)
    if spec is None or spec.loader is None:
        raise PluginError(f"{where}: plugin file {entry!r} is not a Python module; list .py files")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except Exception as e:  # noqa: BLE001 -- any failure of the user's file is reported
        del sys.modules[name]
        raise PluginError(f"{where}: plugin file {entry!r} failed to import"
                          f"{_failure_line(e, real)}: {type(e).__name__}: {e}") from e
    _BY_REALPATH[real] = module
    return module


def import_plugins(entries: Iterable[str], where: str = "scenario") -> list:
    return [import_plugin(entry, where) for entry in entries]
