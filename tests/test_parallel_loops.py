"""The compiled parallel loops of the batch API run one at a time in a process: numba's workqueue
threading layer (the fork-safe layer without TBB) aborts the whole process when two threads launch
parallel loops at once, so every call of one goes through ``scalars.threads_for``."""

import ast
import os
import subprocess
import sys
import textwrap

import pytest

from cdpr_drake.model import formulas, numerics

PACKAGE = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "cdpr_drake")


def _parallel_loops() -> set:
    names = set()
    for module in (formulas, numerics):
        for name in dir(module):
            options = getattr(getattr(module, name), "targetoptions", None)
            if isinstance(options, dict) and options.get("parallel"):
                names.add(name)
    return names


def _called_name(call):
    func = call.func
    if isinstance(func, ast.Attribute):
        return func.attr
    return func.id if isinstance(func, ast.Name) else None


def _inside_threads_for(node, parents) -> bool:
    while node in parents:
        node = parents[node]
        if isinstance(node, ast.With) and any(
                isinstance(item.context_expr, ast.Call)
                and _called_name(item.context_expr) == "threads_for" for item in node.items):
            return True
    return False


def test_every_call_of_a_parallel_loop_is_inside_threads_for():
    loops = _parallel_loops()
    assert {"wire_geometry_of_poses", "null_space_and_feasibility_of_poses",
            "structures_are_singular", "rotations_of_quaternions"} <= loops
    outside, seen = [], 0
    for folder, _, files in os.walk(PACKAGE):
        for name in files:
            if not name.endswith(".py"):
                continue
            path = os.path.join(folder, name)
            with open(path, encoding="utf-8") as f:
                tree = ast.parse(f.read(), path)
            parents = {child: node for node in ast.walk(tree)
                       for child in ast.iter_child_nodes(node)}
            for node in ast.walk(tree):
                if isinstance(node, ast.Call) and _called_name(node) in loops:
                    seen += 1
                    if not _inside_threads_for(node, parents):
                        outside.append(f"{os.path.relpath(path, PACKAGE)}:{node.lineno} "
                                       f"{_called_name(node)}")
    assert seen >= 10
    assert not outside, f"parallel loops called outside `with threads_for(...)`: {outside}"


SCRIPT = textwrap.dedent("""
    import sys, threading
    import numpy as np
    import cdpr_drake as cd
    from cdpr_drake.model import batch
    from cdpr_drake.model.kinematics import singular_structure
    from cdpr_drake.model.run_series import rotation_matrices

    rig = cd.load_rig()
    n = int(sys.argv[1])
    rng = np.random.default_rng(0)
    P = np.asarray(rig.home_position) + rng.normal(scale=0.01, size=(n, 3))
    q = rng.normal(size=(n, 4))

    def work():
        r = batch.analyze_poses(rig, P)
        return (r.feasible.copy(), r.J.copy(), rotation_matrices(q), singular_structure(r.J))

    serial = work()
    results, errors = [], []

    def thread():
        try:
            for _ in range(10):
                results.append(work())
        except Exception as e:
            errors.append(repr(e))

    threads = [threading.Thread(target=thread) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors, errors
    assert len(results) == 40
    for r in results:
        for a, b in zip(r, serial):
            assert np.array_equal(a, b)
    print("ok")
""")


@pytest.mark.parametrize("poses", [100, 5000])  # on the calling thread, and spread over threads
def test_batch_functions_called_from_four_threads_at_once_give_the_serial_results(poses):
    done = subprocess.run([sys.executable, "-c", SCRIPT, str(poses)], capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.strip().endswith("ok")


FORK_SCRIPT = textwrap.dedent("""
    import multiprocessing, threading, time
    import numpy as np
    from cdpr_drake.model import scalars
    from cdpr_drake.model.run_series import rotation_matrices

    rotation_matrices(np.array([[1.0, 0.0, 0.0, 0.0]]))
    held, release = threading.Event(), threading.Event()

    def holder():   # another thread inside a parallel loop's block at the fork
        with scalars.threads_for(1):
            held.set()
            release.wait()

    def child(queue):
        queue.put(rotation_matrices(np.array([[0.0, 1.0, 0.0, 0.0]])).round(12).tolist())

    thread = threading.Thread(target=holder)
    thread.start()
    held.wait()
    fork = multiprocessing.get_context("fork")
    queue = fork.Queue()
    process = fork.Process(target=child, args=(queue,))
    process.start()
    process.join(60)
    alive = process.is_alive()
    if alive:
        process.kill()
    release.set()
    thread.join()
    assert not alive, "the child hung on the parallel loops' lock"
    assert process.exitcode == 0, process.exitcode
    assert queue.get(timeout=5) == [[[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]]]
    print("ok")
""")


def test_a_fork_while_another_thread_runs_a_parallel_loop_leaves_the_child_free():
    done = subprocess.run([sys.executable, "-c", FORK_SCRIPT], capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.strip().endswith("ok")
