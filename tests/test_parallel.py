"""The one runner: here, in worker processes; a dead worker costs only its own call."""

from __future__ import annotations

import os

import pytest

from fiberlab.parallel import run_all


def _double_or_die(x, queue=None):
    if queue is not None:
        queue.put(("started", x))
    if x == 3:
        os._exit(7)  # a worker killed mid-call (out of memory, kill -9)
    return 2 * x


@pytest.mark.parametrize("jobs", [1, 2])
def test_every_call_reports_and_returns(jobs):
    out, said = {}, []
    run_all(
        _double_or_die,
        [(x,) for x in (0, 1, 2)],
        done=out.__setitem__,
        lost=lambda i, exc: None,
        jobs=jobs,
        report=lambda *msg: said.append(msg),
    )
    assert out == {0: 0, 1: 2, 2: 4}
    assert sorted(said) == [("started", 0), ("started", 1), ("started", 2)]


def test_a_dead_worker_costs_only_the_call_that_killed_it():
    out, lost = {}, []
    run_all(
        _double_or_die,
        [(x,) for x in range(6)],
        done=out.__setitem__,
        lost=lambda i, exc: lost.append((i, type(exc).__name__)) or "lost",
        jobs=2,
    )
    assert out == {0: 0, 1: 2, 2: 4, 3: "lost", 4: 8, 5: 10}
    assert lost == [(3, "BrokenProcessPool")]
