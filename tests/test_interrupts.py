"""The latching SIGINT handler of ``safl.interrupts``: a Ctrl-C is either raised at once or
latched and raised at the next check, never dropped."""

import signal

import pytest

from safl import interrupts


@pytest.fixture
def default_sigint():
    """Python's default SIGINT handler for the test, the previous one (and no latch) after."""
    previous = signal.getsignal(signal.SIGINT)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    interrupts.clear()
    yield
    signal.signal(signal.SIGINT, previous)
    interrupts.arm(raise_pending=False)
    interrupts.clear()


def test_deferred_ctrl_c_is_latched_and_raised_by_arm(default_sigint):
    assert interrupts.install(defer=True)
    assert signal.getsignal(signal.SIGINT) is interrupts._handler
    signal.raise_signal(signal.SIGINT)  # deferred: latched, not raised here
    assert interrupts.pending()
    with pytest.raises(KeyboardInterrupt):
        interrupts.arm()
    assert not interrupts.pending()
    interrupts.check()  # consumed: raises no second time


def test_armed_ctrl_c_raises_at_once_and_latches(default_sigint):
    assert interrupts.install()
    with pytest.raises(KeyboardInterrupt):
        signal.raise_signal(signal.SIGINT)
    # had a callback dropped that KeyboardInterrupt, the next check raises it
    assert interrupts.pending()
    with pytest.raises(KeyboardInterrupt):
        interrupts.check()
    interrupts.check()


def test_default_handler_does_not_latch(default_sigint):
    """Negative control: without install(), a dropped Ctrl-C leaves nothing to check."""
    with pytest.raises(KeyboardInterrupt):
        signal.raise_signal(signal.SIGINT)
    assert not interrupts.pending()
    interrupts.check()


def test_a_process_that_ignores_sigint_keeps_ignoring_it(default_sigint):
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    assert not interrupts.install()
    assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
