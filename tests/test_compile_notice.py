"""The one line before the first compilation of the model formulas (scalars.compiled; the
tests compile functions of a module of their own through its private _compile, since
compiled() takes only cdpr_drake.model.formulas' functions)."""

import importlib.util
import os

from cdpr_drake.model import scalars


def _module(path, name, source):
    path.write_text(source)
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_notice_once_while_the_disk_cache_is_missing(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(scalars, "_COMPILED", {})
    monkeypatch.setitem(scalars._notice, "shown", False)
    module = _module(tmp_path / "notice_formulas.py", "notice_formulas",
                     "def double(x):\n    return 2.0 * x\n\n\ndef triple(x):\n    return 3.0 * x\n")
    double = scalars._compile(module.double)
    assert scalars.cache_missing(double)
    assert capsys.readouterr().err == scalars.COMPILE_NOTICE + "\n"
    assert double(1.5) == 3.0          # compiles and writes the cache index
    assert not scalars.cache_missing(double)
    scalars._compile(module.triple)    # also missing, but the line was said in this process
    assert capsys.readouterr().err == ""

    # A new process (a fresh registry) with the cache on disk says nothing.
    monkeypatch.setattr(scalars, "_COMPILED", {})
    monkeypatch.setitem(scalars._notice, "shown", False)
    again = scalars._compile(module.double)
    assert not scalars.cache_missing(again) and again(2.0) == 4.0
    assert capsys.readouterr().err == ""


def test_a_source_newer_than_its_cache_counts_as_missing(tmp_path, monkeypatch):
    monkeypatch.setattr(scalars, "_COMPILED", {})
    monkeypatch.setitem(scalars._notice, "shown", True)
    path = tmp_path / "stale_formulas.py"
    module = _module(path, "stale_formulas", "def inc(x):\n    return x + 1.0\n")
    inc = scalars._compile(module.inc)
    assert inc(1.0) == 2.0 and not scalars.cache_missing(inc)
    index = inc._cache._cache_file._index_path
    os.utime(path, (os.path.getmtime(index) + 10, os.path.getmtime(index) + 10))
    assert scalars.cache_missing(inc)


def test_only_the_formulas_module_is_compiled():
    import pytest

    with pytest.raises(TypeError, match="cdpr_drake.model.formulas"):
        scalars.compiled(os.path.join)
