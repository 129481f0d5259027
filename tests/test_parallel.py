"""The one runner (caveat/common/parallel.py) that collection, evaluation and the quality run share."""

import os

import pytest

from caveat.common.parallel import Failure, JobError, Runner, run_all
from caveat.errors import ConfigError


def square(x: int) -> int:
    if x == 3:
        raise ZeroDivisionError("three")
    if x == 4:
        raise ConfigError("x=4 is not allowed")
    return x * x


@pytest.mark.parametrize("workers", [1, 2])
def test_results_come_back_in_job_order_and_failures_name_their_job(workers):
    assert run_all(square, [(i,) for i in (5, 0, 2, 1)], workers=workers, show=False) == [25, 0, 4, 1]
    with pytest.raises(JobError, match=r"jobs x=3 failed: ZeroDivisionError: three") as err:
        run_all(square, [(1,), (3,)], workers=workers, show=False, label=lambda j: f"x={j[0]}")
    assert "Traceback" in str(err.value)  # the worker's own traceback travels with it
    with pytest.raises(ConfigError, match="x=4 is not allowed"):  # a user error stays a user error
        run_all(square, [(4,)], workers=workers, show=False)


def pid(_: int) -> int:
    return os.getpid()


def test_local_workers_never_outnumber_the_jobs():
    """A single job runs in this process (no pool to spawn); two jobs on two workers run in two others."""
    assert run_all(pid, [(0,)], workers=2, show=False) == [os.getpid()]
    pids = run_all(pid, [(0,), (1,), (2,), (3,)], workers=2, show=False)
    assert os.getpid() not in pids and 1 <= len(set(pids)) <= 2


def test_a_failed_job_is_returned_not_raised_by_the_runner():
    with Runner("local", 2) as r:
        handles = [r.submit(square, 3), r.submit(square, 6)]
        done = []
        while len(done) < 2:
            done += [h for h in r.wait([h for h in handles if h not in done])]
        out = [r.result(h) for h in handles]
    assert isinstance(out[0], Failure) and "ZeroDivisionError" in out[0].error and out[1] == 36
    with pytest.raises(ConfigError, match="runner must be one of"):
        Runner("threads", 2)
