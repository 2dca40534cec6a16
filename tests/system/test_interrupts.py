"""wallmo.system.masters.interrupts in this process: SIGINT inside a deferred block waits for the next
checkpoint, and reaches the handler the program had; children started inside never see it.
The signal is sent by the test itself (os.kill), so it arrives when the test says."""
from __future__ import annotations

import os
import signal
import subprocess
import sys

import pytest

from wallmo.system.masters import interrupts


def sigint() -> None:
    """SIGINT to this process; Python runs its handler before the next line."""
    os.kill(os.getpid(), signal.SIGINT)


@pytest.fixture
def handler():
    """A SIGINT handler of the program's own (recording its calls), restored afterwards."""
    calls: list[int] = []
    old = signal.signal(signal.SIGINT, lambda signum, frame: calls.append(signum))
    yield calls
    signal.signal(signal.SIGINT, old)


def test_inside_a_block_the_interrupt_waits_for_the_checkpoint(handler):
    with interrupts.deferred():
        sigint()
        assert handler == [] and interrupts.interrupted()
        interrupts.checkpoint()
        assert handler == [signal.SIGINT] and not interrupts.interrupted()
    assert handler == [signal.SIGINT]                   # delivered once, not again at the end
    assert signal.getsignal(signal.SIGINT) is not interrupts._handler   # the program's handler is back


def test_nested_blocks_deliver_at_the_end_of_the_outermost(handler):
    with interrupts.deferred():
        with interrupts.deferred():
            sigint()
        assert handler == []
    assert handler == [signal.SIGINT]


def test_keyboard_interrupt_comes_out_of_the_block_not_out_of_its_middle():
    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    reached = []
    try:
        with pytest.raises(KeyboardInterrupt):
            with interrupts.deferred():
                sigint()
                reached.append("after the signal")     # what an FMU's code would still run
    finally:
        signal.signal(signal.SIGINT, old)
    assert reached == ["after the signal"]


def test_an_ignored_sigint_stays_ignored():
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with interrupts.deferred():
            sigint()
            interrupts.checkpoint()
            assert not interrupts.interrupted()
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, old)


def test_children_never_see_sigint_and_this_process_still_does(handler):
    mask = "import signal; print(signal.SIGINT in signal.pthread_sigmask(signal.SIG_BLOCK, []))"
    with interrupts.children_ignore_sigint():
        child = subprocess.Popen([sys.executable, "-c", mask], stdout=subprocess.PIPE, text=True)
        sigint()
        assert handler == []
    assert handler == [signal.SIGINT]                   # not lost: delivered at the block's end
    assert child.communicate(timeout=600)[0] == "True\n"
    assert signal.SIGINT not in signal.pthread_sigmask(signal.SIG_BLOCK, [])
