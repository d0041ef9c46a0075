"""The one line before the first compilation of the package's compiled functions: said when
numba really compiles one (its disk cache has none), once per process, and never for a load
from the cache or a dispatcher that is made but not called (the tests compile functions of a
module of their own, named inside the package, through scalars' private _compile, since
compiled() takes only cdpr_drake.model.formulas' functions)."""

import importlib.util
import os

import pytest

from cdpr_drake.model import scalars


def _module(path, name, source):
    path.write_text(source)
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _fresh_process(monkeypatch):
    monkeypatch.setattr(scalars, "_COMPILED", {})
    monkeypatch.setitem(scalars._notice, "shown", False)


SOURCE = "def double(x):\n    return 2.0 * x\n\n\ndef triple(x):\n    return 3.0 * x\n"


def test_notice_once_when_a_compilation_starts(tmp_path, monkeypatch, capsys):
    _fresh_process(monkeypatch)
    module = _module(tmp_path / "notice_formulas.py", "cdpr_drake.notice_formulas", SOURCE)
    double, triple = scalars._compile(module.double), scalars._compile(module.triple)
    assert capsys.readouterr().err == ""     # made, not called: nothing compiles yet
    assert double(1.5) == 3.0                # compiles (and writes the disk cache)
    assert capsys.readouterr().err == scalars.COMPILE_NOTICE + "\n"
    assert triple(1.5) == 4.5                # compiles too; the line was said in this process
    assert capsys.readouterr().err == ""

    # A new process (a fresh registry) with the cache on disk loads it and says nothing.
    _fresh_process(monkeypatch)
    again = scalars._compile(module.double)
    assert again(2.0) == 4.0
    assert capsys.readouterr().err == ""


def test_a_compilation_outside_the_package_says_nothing(tmp_path, monkeypatch, capsys):
    _fresh_process(monkeypatch)
    module = _module(tmp_path / "elsewhere.py", "elsewhere", SOURCE)
    assert scalars._compile(module.double)(1.0) == 2.0
    assert capsys.readouterr().err == ""


def test_only_the_formulas_module_is_compiled():
    with pytest.raises(TypeError, match="cdpr_drake.model.formulas"):
        scalars.compiled(os.path.join)
