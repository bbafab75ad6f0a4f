"""``graph/nodes.py``'s retry of a provider call: transient errors only, within the deadline, and
never after the caller stopped waiting."""

from __future__ import annotations

import threading
import time

import pytest

from chatstitch.graph.nodes import call_with_deadline, invoke_with_retries, transient


class Refused(Exception):
    def __init__(self, status_code: int) -> None:
        super().__init__(f"HTTP {status_code}")
        self.status_code = status_code


class APIConnectionError(Exception):  # named as the OpenAI and Anthropic SDKs name theirs
    pass


class APITimeoutError(APIConnectionError):
    pass


def _flaky(*failures: Exception):
    """A call that raises ``failures`` in turn, then answers 'ok'; ``tries`` counts the calls."""
    queue = list(failures)
    tries = []

    def call() -> str:
        tries.append(time.monotonic())
        if queue:
            raise queue.pop(0)
        return "ok"

    return call, tries


def test_transient_errors_are_rate_limits_overload_and_dropped_connections():
    assert transient(Refused(429)) and transient(Refused(503)) and transient(Refused(529))
    assert transient(APITimeoutError()) and transient(APIConnectionError())
    assert not transient(Refused(400)) and not transient(Refused(401)) and not transient(ValueError("x"))


def test_a_transient_error_is_tried_again_and_a_lasting_one_is_not():
    call, tries = _flaky(Refused(429), Refused(503))
    answer = invoke_with_retries(call, threading.Event(), deadline=time.monotonic() + 10, delays=(0.01, 0.01))
    assert answer == "ok" and len(tries) == 3
    call, tries = _flaky(Refused(400))
    with pytest.raises(Refused):
        invoke_with_retries(call, threading.Event(), deadline=time.monotonic() + 10, delays=(0.01,))
    assert len(tries) == 1


def test_no_retry_without_delays_past_the_deadline_or_once_abandoned():
    call, tries = _flaky(Refused(429))
    with pytest.raises(Refused):
        invoke_with_retries(call, threading.Event(), deadline=time.monotonic() + 10, delays=())
    call, tries = _flaky(Refused(429))
    with pytest.raises(Refused):  # the wait before the next try would pass the deadline
        invoke_with_retries(call, threading.Event(), deadline=time.monotonic() + 0.05, delays=(1.0,))
    assert len(tries) == 1
    abandoned = threading.Event()
    abandoned.set()
    call, tries = _flaky(Refused(429))
    with pytest.raises(Refused):
        invoke_with_retries(call, abandoned, deadline=time.monotonic() + 10, delays=(0.01,))
    assert len(tries) == 1


def test_the_deadline_abandons_the_call_and_its_retries():
    call, tries = _flaky(*[Refused(503)] * 10)
    with pytest.raises(TimeoutError):
        call_with_deadline(
            lambda abandoned: invoke_with_retries(
                call, abandoned, deadline=time.monotonic() + 60, delays=(0.2,) * 9
            ),
            0.05,
        )
    time.sleep(0.5)  # the abandoned thread saw the flag during its wait and stopped
    assert len(tries) == 1
