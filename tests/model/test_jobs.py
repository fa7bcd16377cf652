"""Jobs run inline: results in job order, progress after each."""

from __future__ import annotations

from functools import partial

from analysis.model.jobs import run_inline


def test_run_inline_in_order_with_progress() -> None:
    calls: list[tuple[int, int]] = []
    jobs = [partial(pow, i, 2) for i in range(4)]
    assert run_inline(jobs, lambda done, total: calls.append((done, total))) == [0, 1, 4, 9]
    assert calls == [(1, 4), (2, 4), (3, 4), (4, 4)]
    assert run_inline([]) == []
