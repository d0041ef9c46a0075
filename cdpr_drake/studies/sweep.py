"""Parameter sweeps: many scenarios run on Dask, one table row per run.

A sweep file (YAML) names a base scenario and what varies::

    base: paper_section6              # a shipped scenario's name, a file (relative to this
                                      # file) or a scenario mapping
    overrides: [duration=1.0]         # optional key.path=value layers on the base
    grid:                             # full product of the lists (dotted scenario paths)
      wind.airspeed: [20.0, 30.0]
      controller.kp: [[10, 10, 5.5, 5.5, 5.5, 5.5, 5.5, 5.5], [20, 20, 11, 11, 11, 11, 11, 11]]
    samples:                          # ... or seeded random draws instead of a grid
      count: 8
      seed: 1
      parameters:
        wind.airspeed: {uniform: [20.0, 40.0]}      # also normal: [mean, std],
        random_seed: {integers: [0, 1000]}          # loguniform: [lo, hi], choice: [a, b, ...]
    variants:                         # named whole blocks by YAML tag; crossed with the above
      stiffness: {tension.criterion: !StiffnessCriterion {}}
      min_tension: {tension.criterion: !MinTensionCriterion {}}

Each run is the base with its point's values layered on (as ``--set`` would), simulated by
:func:`cdpr_drake.sim.simulate.simulate` into its own folder ``DIR/runs/<run id>/``. The runs go to
Dask (``dask.distributed``): a :class:`~distributed.LocalCluster` of ``workers`` processes, or an
existing cluster by scheduler address. A Scenario pickles through its YAML text, so the
workers re-import its plugins. ``DIR/sweep.csv`` has one row per run (:data:`METRIC_COLUMNS`
after the varied values, whose columns are their dotted paths, and ``variant``), rewritten as
runs finish; a run that fails is a row with ``status`` ``failed`` and its ``error``. A run
folder with a ``sweep_row.json`` of status ``ok`` is finished: running the same sweep again
skips it (the run id is a hash of the run's whole scenario, so an edited sweep re-runs only
what changed). ``DIR/figures/<path>.png`` plots each metric against each varied parameter, a colour per variant.
"""

from __future__ import annotations

import contextlib
import copy
import csv
import hashlib
import itertools
import json
import math
import os
import re
import time
from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np
from cdpr_drake.scenario.layering import dump_document
from cdpr_drake.scenario.scenario import (
    Scenario, ScenarioError, apply_overrides, check_consistency, load_scenario,
    scenario_from_yaml, scenario_to_yaml)
from cdpr_drake.sim.simulate import simulate
from cdpr_drake.studies.metrics import run_metrics

from cdpr_drake.model.yaml_text import YamlTextError, read_yaml_document

__all__ = ["SweepError", "SweepSpec", "SweepRun", "SweepResult", "load_sweep", "sweep_runs",
           "sweep", "run_one", "plot_sweep", "sweep_figure", "METRIC_COLUMNS",
           "DISTRIBUTIONS"]

#: Metric columns of ``sweep.csv`` (SI; see :func:`cdpr_drake.studies.metrics.run_metrics`), after the
#: run id, the variant and the varied values.
METRIC_COLUMNS = (
    "status", "error", "health", "wall_time", "realtime_factor",
    "pitch_err_rms", "pitch_err_max", "x_err_rms", "x_err_max", "z_err_rms", "z_err_max",
    "tension_min", "tension_max", "actual_tension_min", "actual_tension_max",
    "torque_abs_max", "torque_applied_abs_max",
    "k_xx_min", "k_xx_max", "k_zz_min", "k_zz_max", "k_beta_beta_min", "k_beta_beta_max",
    "infeasible_samples", "slack_samples", "folder",
)

#: Metrics drawn in the figures against each varied parameter, with their units.
FIGURE_METRICS = {"pitch_err_rms": "rad", "pitch_err_max": "rad", "x_err_rms": "m",
                  "z_err_rms": "m", "actual_tension_max": "N", "torque_abs_max": "N m",
                  "k_beta_beta_min": "N m/rad", "k_xx_min": "N/m"}

#: ``samples.parameters`` distributions: name -> number of arguments (``choice``: any).
DISTRIBUTIONS = {"uniform": 2, "loguniform": 2, "normal": 2, "integers": 2, "choice": None}

ROW_FILE = "sweep_row.json"


class SweepError(ValueError):
    """A sweep file or argument is invalid; the message names the field and the fix."""


@dataclass
class SweepSpec:
    """A parsed sweep file (see the module doc). ``base`` is a Scenario once loaded."""

    base: object
    grid: dict = field(default_factory=dict)
    samples: Optional[dict] = None
    variants: dict = field(default_factory=dict)
    source: str = "sweep"


@dataclass
class SweepRun:
    """One run of a sweep: its id, variant, the varied values (dotted path -> value) and the
    layered Scenario."""

    run_id: str
    variant: Optional[str]
    values: dict
    scenario: object


@dataclass
class SweepResult:
    """What :func:`sweep` returns: the rows (run order), and where the table and figures are."""

    rows: list
    csv_path: str
    figures: dict
    parameters: list
    skipped: int = 0

    def failed(self) -> list:
        return [r for r in self.rows if r.get("status") != "ok"]


# --------------------------------------------------------------------------------------------
# The sweep file.
# --------------------------------------------------------------------------------------------


def load_sweep(spec, base_dir: Optional[str] = None) -> SweepSpec:
    """A :class:`SweepSpec` from a sweep YAML path, a mapping (the file's document; tags as
    pydrake's untyped loader gives them, ``{"_tag": "!Name", ...}``) or a SweepSpec. The base
    scenario is loaded here; ``base_dir`` resolves a relative base file (default: the sweep
    file's folder, or the working directory for a mapping)."""
    if isinstance(spec, SweepSpec):
        return spec
    source = "sweep"
    if isinstance(spec, (str, os.PathLike)):
        path = os.fspath(spec)
        if not os.path.isfile(path):
            raise SweepError(f"sweep file {path!r} does not exist; pass a sweep YAML file "
                             f"(base:, grid: or samples:, variants:)")
        source = f"sweep {path!r}"
        try:
            _, document = read_yaml_document(path, source)
        except YamlTextError as e:
            raise SweepError(str(e)) from None
        document = {} if document is None else document
        base_dir = os.path.dirname(os.path.abspath(path)) if base_dir is None else base_dir
    else:
        document = copy.deepcopy(spec)
    if not isinstance(document, dict):
        raise SweepError(f"{source}: the document is a {type(document).__name__}; a sweep is a "
                         f"mapping with base:, grid: or samples:, and variants:")
    unknown = sorted(set(document) - {"base", "overrides", "grid", "samples", "variants"})
    if unknown:
        raise SweepError(f"{source}: unknown key(s) {unknown}; a sweep has base, overrides, "
                         f"grid, samples and variants")
    base = _load_base(document.get("base"), document.get("overrides", []), source, base_dir)
    grid = document.get("grid") or {}
    samples = document.get("samples")
    if grid and samples:
        raise SweepError(f"{source}: both grid and samples are given; use one of them (a grid "
                         f"of value lists, or seeded random samples)")
    if not isinstance(grid, dict):
        raise SweepError(f"{source}: grid is a {type(grid).__name__}; give a mapping of dotted "
                         f"scenario paths to lists of values, e.g. wind.airspeed: [20, 30]")
    for path, values in grid.items():
        _check_path(path, f"{source}: grid")
        if not isinstance(values, list) or not values:
            raise SweepError(f"{source}: grid.{path} is {values!r}; give a non-empty list of "
                             f"values")
    if samples is not None:
        _check_samples(samples, source)
    variants = document.get("variants") or {}
    if not isinstance(variants, dict):
        raise SweepError(f"{source}: variants is a {type(variants).__name__}; give a mapping "
                         f"of names to mappings of dotted paths to values")
    for name, changes in variants.items():
        if not re.fullmatch(r"[A-Za-z0-9_.-]+", str(name)):
            raise SweepError(f"{source}: variant name {name!r}; use letters, digits, _ . -")
        if not isinstance(changes, dict):
            raise SweepError(f"{source}: variants.{name} is {changes!r}; give a mapping of "
                             f"dotted paths to values, e.g. tension.criterion: "
                             f"!MinTensionCriterion {{}}")
        for path in changes:
            _check_path(path, f"{source}: variants.{name}")
    return SweepSpec(base, dict(grid), samples, dict(variants), source)


def _load_base(base, overrides, source, base_dir):
    if isinstance(overrides, str):
        overrides = [overrides]
    if not isinstance(overrides, list) or not all(isinstance(o, str) for o in overrides):
        raise SweepError(f"{source}: overrides is {overrides!r}; give a list of "
                         f"key.path=value strings")
    try:
        if base is None or isinstance(base, str):
            name = base
            if isinstance(base, str) and base_dir and not os.path.isabs(base) and \
                    os.path.isfile(os.path.join(base_dir, base)):
                name = os.path.join(base_dir, base)
            return load_scenario(name, overrides=overrides, consistency=False)
        if isinstance(base, Scenario):
            return apply_overrides(base, overrides, consistency=False)
        if isinstance(base, dict):
            scenario = scenario_from_yaml(dump_document(base), base_dir=base_dir,
                                          consistency=False)
            return apply_overrides(scenario, overrides, consistency=False)
    except ScenarioError as e:
        raise SweepError(f"{source}: base: {e}") from None
    raise SweepError(f"{source}: base is a {type(base).__name__}; give a shipped scenario name, "
                     f"a scenario file or a scenario mapping")


def _check_path(path, where):
    if not isinstance(path, str) or not all(k.isidentifier() for k in path.split(".")):
        raise SweepError(f"{where}: {path!r} is not a dotted path of scenario fields (e.g. "
                         f"wind.airspeed, tension.criterion)")


def _check_samples(samples, source):
    where = f"{source}: samples"
    if not isinstance(samples, dict):
        raise SweepError(f"{where} is {samples!r}; give count:, seed: and parameters:")
    unknown = sorted(set(samples) - {"count", "seed", "parameters"})
    if unknown:
        raise SweepError(f"{where}: unknown key(s) {unknown}; use count, seed, parameters")
    count = samples.get("count")
    if not isinstance(count, int) or isinstance(count, bool) or count < 1:
        raise SweepError(f"{where}.count is {count!r}; give a whole number of runs >= 1")
    seed = samples.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise SweepError(f"{where}.seed is {seed!r}; give a whole number >= 0 (the draws repeat "
                         f"for the same seed)")
    parameters = samples.get("parameters")
    if not isinstance(parameters, dict) or not parameters:
        raise SweepError(f"{where}.parameters is {parameters!r}; give a mapping of dotted paths "
                         f"to distributions, e.g. wind.airspeed: {{uniform: [20, 40]}}")
    for path, dist in parameters.items():
        _check_path(path, f"{where}.parameters")
        ok = isinstance(dist, dict) and len(dist) == 1 and next(iter(dist)) in DISTRIBUTIONS
        if ok:
            (kind, args), = dist.items()
            want = DISTRIBUTIONS[kind]
            ok = isinstance(args, list) and (len(args) == want if want else len(args) >= 1)
            if ok and kind != "choice":
                ok = all(isinstance(a, (int, float)) and not isinstance(a, bool)
                         and math.isfinite(a) for a in args)
                if ok and kind in ("uniform", "integers", "loguniform"):
                    ok = args[0] <= args[1] and (kind != "loguniform" or args[0] > 0)
                if ok and kind == "normal":
                    ok = args[1] >= 0
        if not ok:
            raise SweepError(
                f"{where}.parameters.{path} is {dist!r}; give one of {{uniform: [lo, hi]}}, "
                f"{{loguniform: [lo, hi]}} (0 < lo), {{normal: [mean, std]}}, "
                f"{{integers: [lo, hi]}} (both included) or {{choice: [a, b, ...]}}")


def _draw(rng, kind, args):
    if kind == "uniform":
        return float(rng.uniform(args[0], args[1]))
    if kind == "loguniform":
        return float(math.exp(rng.uniform(math.log(args[0]), math.log(args[1]))))
    if kind == "normal":
        return float(rng.normal(args[0], args[1]))
    if kind == "integers":
        return int(rng.integers(int(args[0]), int(args[1]) + 1))
    return copy.deepcopy(args[int(rng.integers(0, len(args)))])


def _points(spec: SweepSpec) -> list:
    """The parameter points (dotted path -> value), in run order."""
    if spec.grid:
        paths = list(spec.grid)
        return [dict(zip(paths, combo)) for combo in itertools.product(*spec.grid.values())]
    if spec.samples is not None:
        rng = np.random.default_rng(int(spec.samples.get("seed", 0)))
        params = spec.samples["parameters"]
        return [{path: _draw(rng, *next(iter(dist.items()))) for path, dist in params.items()}
                for _ in range(int(spec.samples["count"]))]
    return [{}]


def _nested(values: dict) -> dict:
    """{"a.b": 1, "a.c": 2} -> {"a": {"b": 1, "c": 2}}."""
    document = {}
    for path, value in values.items():
        keys = path.split(".")
        node = document
        for key in keys[:-1]:
            node = node.setdefault(key, {})
            if not isinstance(node, dict):
                raise SweepError(f"{path!r} goes inside a value another path sets")
        node[keys[-1]] = _tagged(value)
    return document


def _tagged(value):
    """A value as the untyped loader gives it; a string starting with ``!`` is read as YAML
    (``"!MinTensionCriterion {}"``), so that Python callers can name blocks by tag too."""
    if isinstance(value, str) and value.lstrip().startswith("!"):
        from pydrake.common.yaml import yaml_load

        return yaml_load(data=f"value: {value}")["value"]
    return copy.deepcopy(value)


def _layered(base, values: dict, where: str):
    if not values:
        return copy.deepcopy(base)
    try:
        # The checks between fields wait for the last layer (sweep_runs).
        return scenario_from_yaml(dump_document(_nested(values)), defaults=base,
                                  consistency=False)
    except ScenarioError as e:
        raise SweepError(f"{where}: {e}") from None


def sweep_runs(spec) -> list:
    """Every :class:`SweepRun` of a sweep, in run order: each variant (or none) crossed with
    each grid point or sample. Raises SweepError naming the first run whose values the
    scenario rejects."""
    spec = load_sweep(spec)
    variants = list(spec.variants.items()) or [(None, {})]
    runs, seen = [], {}
    for variant, changes in variants:
        where = f"{spec.source}: variant {variant}" if variant else spec.source
        with_variant = _layered(spec.base, changes, where)
        for point in _points(spec):
            scenario = _layered(with_variant, point, f"{where}, values {point}")
            try:
                check_consistency(scenario, where="scenario")
            except ScenarioError as e:
                raise SweepError(f"{where}, values {point}: {e}") from None
            text = scenario_to_yaml(scenario)
            run_id = hashlib.sha1(text.encode()).hexdigest()[:12]
            if run_id in seen:
                raise SweepError(f"{spec.source}: two runs are the same scenario ({seen[run_id]} "
                                 f"and {point}{' in ' + variant if variant else ''}); remove "
                                 f"the repeated value")
            seen[run_id] = point
            runs.append(SweepRun(run_id, variant, point, scenario))
    return runs


# --------------------------------------------------------------------------------------------
# One run (what a Dask worker executes).
# --------------------------------------------------------------------------------------------


def run_one(scenario, folder: str, extra: Optional[dict] = None) -> dict:
    """Simulate ``scenario`` into ``folder`` and return its row: the metrics of
    :func:`cdpr_drake.studies.metrics.run_metrics`, the wall time, ``status`` "ok", and the health
    verdict when the run has one (``results.health``); a failure gives status "failed" and
    ``error``. The row is also written to ``folder/sweep_row.json`` (last, so that a folder
    with it holds a finished run). Never raises for a failing simulation."""
    row = dict(extra or {})
    row["folder"] = os.path.abspath(folder)
    start = time.perf_counter()
    try:
        with np.errstate(all="ignore"):
            results = simulate(scenario, output=folder)
        row["wall_time"] = time.perf_counter() - start
        row["realtime_factor"] = results.stats.get("realtime_factor")
        metrics = run_metrics(results, scenario.load_rig())
        row.update({k: v for k, v in metrics.items() if k in METRIC_COLUMNS})
        health = getattr(results, "health", None)
        if health is not None:
            row["health"] = getattr(health, "verdict", str(health))
        row["status"] = "ok"
    except Exception as e:  # noqa: BLE001 -- a failed run is a row, not a crashed sweep
        row["wall_time"] = time.perf_counter() - start
        row["status"] = "failed"
        row["error"] = " ".join(f"{type(e).__name__}: {e}".split())[:500]
    os.makedirs(folder, exist_ok=True)
    _write_json(os.path.join(folder, ROW_FILE), row)
    return row


def _write_json(path, data):
    tmp = f"{path}.tmp-{os.getpid()}"
    with open(tmp, "w") as f:
        json.dump(data, f, indent=1, default=_jsonable)
    os.replace(tmp, path)


def _jsonable(x):
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    return str(x)


def _finished_row(folder, run_id):
    path = os.path.join(folder, ROW_FILE)
    if not os.path.isfile(path):
        return None
    try:
        with open(path) as f:
            row = json.load(f)
    except (OSError, ValueError):
        return None
    return row if row.get("status") == "ok" and row.get("run_id") == run_id else None


# --------------------------------------------------------------------------------------------
# The sweep.
# --------------------------------------------------------------------------------------------


def sweep(spec, output: str, *, workers: Optional[int] = None, scheduler: Optional[str] = None,
          progress: Optional[Callable[[int, int], None]] = None, figures: bool = True
          ) -> SweepResult:
    """Run a sweep (a sweep file, its mapping or a :class:`SweepSpec`) on Dask into
    ``output``: one run folder per run under ``output/runs``, ``output/sweep.csv`` and the
    figures ``output/figures/<path>.png``.

    ``scheduler``: the address of a running Dask scheduler (``tcp://host:8786``); else a
    LocalCluster of ``workers`` processes (default: the CPU count, at most the number of
    runs), one thread each, closed at the end. ``progress(done, total)`` is called as runs
    finish (skipped runs count as done at the start). Finished runs (see the module doc) are
    not run again.
    """
    if workers is not None and scheduler is not None:
        raise SweepError("give either workers (a local cluster) or scheduler (an existing "
                         "cluster's address), not both")
    if workers is not None and (not isinstance(workers, int) or isinstance(workers, bool)
                                or workers < 1):
        raise SweepError(f"workers is {workers!r}; give a whole number of processes >= 1")
    runs = sweep_runs(spec)
    parameters = _parameters(runs)
    runs_dir = os.path.join(output, "runs")
    os.makedirs(runs_dir, exist_ok=True)
    rows = {}
    todo = []
    for run in runs:
        folder = os.path.join(runs_dir, _folder_name(run))
        done = _finished_row(folder, run.run_id)
        if done is not None:
            done["skipped"] = True
            rows[run.run_id] = done
        else:
            todo.append((run, folder))
    skipped = len(rows)
    csv_path = os.path.join(output, "sweep.csv")
    total = len(runs)
    if progress is not None:
        progress(skipped, total)
    if todo:
        for row in _execute(todo, workers, scheduler):
            rows[row["run_id"]] = row
            _write_csv(csv_path, [rows[r.run_id] for r in runs if r.run_id in rows], parameters)
            if progress is not None:
                progress(len(rows), total)
    ordered = [rows[r.run_id] for r in runs]
    _write_csv(csv_path, ordered, parameters)
    paths = plot_sweep(ordered, parameters, os.path.join(output, "figures")) if figures else {}
    return SweepResult(ordered, csv_path, paths, parameters, skipped)


@contextlib.contextmanager
def dask_client(workers: Optional[int] = None, scheduler: Optional[str] = None, tasks: int = 1):
    """A Dask client for ``tasks`` independent runs: on the scheduler at ``scheduler`` (raises
    :class:`SweepError` when none answers), else on a local cluster of ``workers`` processes
    (default: the CPUs; never more than ``tasks``), one thread each, its dashboard on a free
    port. The sweep and the tunnel test's seeded repeats both run through it."""
    from distributed import Client, LocalCluster

    cluster = None
    if scheduler is None:
        n = max(1, min(tasks, workers or os.cpu_count() or 1))
        # The dashboard on a free port: Dask's own 8787 warns when another cluster holds it.
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               dashboard_address=":0")
        client = Client(cluster)
    else:
        try:
            client = Client(scheduler, timeout=30)
        except (OSError, TimeoutError) as e:
            raise SweepError(f"no Dask scheduler answers at {scheduler!r} ({e}); start one "
                             f"with `dask scheduler` or run on local workers (--workers N)"
                             ) from None
    try:
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _execute(todo, workers, scheduler):
    """Yield each run's row as it finishes, on Dask."""
    from distributed import as_completed

    with dask_client(workers, scheduler, len(todo)) as client:
        futures = {}
        for run, folder in todo:
            extra = {"run_id": run.run_id, "variant": run.variant, **_display(run.values)}
            future = client.submit(run_one, run.scenario, folder, extra, pure=False,
                                   key=f"cdpr-run-{run.run_id}-{time.time_ns()}")
            futures[future] = (run, folder, extra)
        for future in as_completed(futures):
            run, folder, extra = futures[future]
            try:
                row = future.result()
            except Exception as e:  # noqa: BLE001 -- a lost worker: the run is a failed row
                row = dict(extra, folder=os.path.abspath(folder), status="failed",
                           error=" ".join(f"{type(e).__name__}: {e}".split())[:500])
            yield row


def _parameters(runs) -> list:
    """The varied columns: ``variant`` when there are variants, then the dotted paths."""
    paths = []
    for run in runs:
        for path in run.values:
            if path not in paths:
                paths.append(path)
    return (["variant"] if any(r.variant for r in runs) else []) + paths


def _display(values: dict) -> dict:
    """Varied values as table cells: numbers and strings as they are, others as JSON."""
    out = {}
    for path, value in values.items():
        if isinstance(value, (int, float, str, bool)) or value is None:
            out[path] = value
        else:
            out[path] = json.dumps(_untag(value), separators=(",", ":"))
    return out


def _untag(value):
    if isinstance(value, dict):
        return {k: _untag(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_untag(v) for v in value]
    return value


def _folder_name(run) -> str:
    label = "_".join(f"{p.split('.')[-1]}-{v}" for p, v in _display(run.values).items()
                     if isinstance(v, (int, float)) and not isinstance(v, bool))
    label = re.sub(r"[^A-Za-z0-9_.-]+", "", label)[:60]
    parts = [run.variant] if run.variant else []
    if label:
        parts.append(label)
    parts.append(run.run_id)
    return "_".join(parts)


def _write_csv(path, rows, parameters):
    columns = ["run_id"] + parameters + list(METRIC_COLUMNS)
    tmp = f"{path}.tmp-{os.getpid()}"
    with open(tmp, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns, extrasaction="ignore")
        writer.writeheader()
        for row in rows:
            writer.writerow({c: _cell(row.get(c)) for c in columns})
    os.replace(tmp, path)


def _cell(value):
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    return value


# --------------------------------------------------------------------------------------------
# Figures.
# --------------------------------------------------------------------------------------------


def plot_sweep(rows, parameters, folder) -> dict:
    """One PNG per varied parameter (``<folder>/<path>.png``, :func:`sweep_figure`) of the
    finished runs. Returns {parameter: path}."""
    ok = [r for r in rows if r.get("status") == "ok"]
    if not ok or not parameters:
        return {}
    os.makedirs(folder, exist_ok=True)
    out = {}
    for parameter in parameters:
        fig = sweep_figure(ok, parameter)
        path = os.path.join(folder, re.sub(r"[^A-Za-z0-9_.-]+", "_", parameter) + ".png")
        fig.savefig(path)
        out[parameter] = path
    return out


def sweep_figure(rows, parameter):
    """Each metric of :data:`FIGURE_METRICS` against ``parameter`` over ``rows`` (finished
    runs; categorical values on an evenly spaced axis), each variant in its own colour, named
    in the figure's legend. Returns the matplotlib Figure."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    values = [r.get(parameter) for r in rows]
    numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)
    if numeric:
        x, ticks = np.asarray(values, float), None
    else:
        labels = sorted({str(v) for v in values})
        x = np.asarray([labels.index(str(v)) for v in values], float)
        ticks = labels
    variants = list(dict.fromkeys(r.get("variant") or "" for r in rows))
    of_variant = np.asarray([variants.index(r.get("variant") or "") for r in rows])
    fig = Figure(figsize=(10, 6), dpi=90)
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, 4).ravel()
    for ax, (metric, unit) in zip(axes, FIGURE_METRICS.items()):
        y = np.asarray([r.get(metric, np.nan) if r.get(metric) is not None else np.nan
                        for r in rows], float)
        for k, variant in enumerate(variants):
            mask = of_variant == k
            ax.plot(x[mask], y[mask], "o", color=f"C{k % 10}", label=variant or "runs")
        ax.set_title(f"{metric} [{unit}]", fontsize=8)
        ax.tick_params(labelsize=7)
        if ticks is not None:
            ax.set_xticks(range(len(ticks)))
            ax.set_xticklabels([t[:16] for t in ticks], rotation=30, fontsize=6)
        ax.grid(True, alpha=0.3)
    fig.suptitle(f"sweep: metrics against {parameter} ({len(rows)} finished runs)",
                 fontsize=9)
    fig.tight_layout(rect=(0, 0, 0.86 if variants != [""] else 1, 1))
    if variants != [""]:
        handles, names = axes[0].get_legend_handles_labels()
        fig.legend(handles, names, loc="center right", title="variant", fontsize=7,
                   title_fontsize=8)
    return fig
