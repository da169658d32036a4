"""Ctrl-C while a compiled kernel calls back into numba's Python code."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import pytest

from usmdrive import interrupts, jit

pytestmark = pytest.mark.skipif(not jit.enabled(), reason="the kernels are off")

#: Soft starts in which the n-th kernel callback gets a SIGINT while it runs: kernels
#: loaded on first use (as ``usmdrive sweep`` loads them) call
#: ``numba.core.serialize._numba_unpickle`` as they load (the first calls) and as they
#: box the arrays they return (later ones).
#: The spy carries numba's module name, so its frame is numba's as the real one's is.
SCRIPT = """
import contextlib, signal, sys, time
import numba.core.serialize as serialize
from usmdrive import interrupts, params
from usmdrive.protocol import Interpreter
from usmdrive.sim import Engine

deferring = (interrupts.interrupts_deferred_from_numba() if sys.argv[1] == "install"
             else contextlib.nullcontext())
namespace = {"__name__": serialize.__name__, "_real": serialize._numba_unpickle,
             "_signal": signal, "_armed": [True], "_hit": [], "_calls": [0],
             "_at": int(sys.argv[2])}
exec('''
def spy(*args):
    _calls[0] += 1
    if _armed and _calls[0] == _at:
        _armed.pop()
        _hit.append(True)
        _signal.raise_signal(_signal.SIGINT)  # handled while this frame runs
        for _ in range(3):
            pass
    return _real(*args)
''', namespace)
serialize._numba_unpickle = namespace["spy"]

def soft_start():
    engine = Engine(params.load())
    Interpreter(engine.firmware).feed(b"OUTP ON\\n")
    engine.step(0.05)

outcome = "none"
try:
    with deferring:
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline:  # the interrupt may come a moment later
            soft_start()
except BaseException as exc:
    outcome = type(exc).__name__ + ("" if exc.__context__ is None else "+context")
print(outcome, bool(namespace["_hit"]))
"""


def _outcome(handler: str, call: int) -> str:
    proc = subprocess.run(
        [sys.executable, "-c", SCRIPT, handler, str(call)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, (proc.returncode, proc.stderr[-2000:])
    return proc.stdout.strip()


def test_python_s_own_handler_there_turns_ctrl_c_into_a_system_error() -> None:
    # A canary of the numba behaviour usmdrive.interrupts exists for: compiled code does
    # not pass on a KeyboardInterrupt raised in its callback (one raised while a kernel
    # loads crashes the process: SIGSEGV). If numba fixes that, this test says so.
    assert _outcome("default", 100) == "SystemError+context True"


@pytest.mark.parametrize("call", [1, 100], ids=["loading", "boxing"])
def test_ctrl_c_there_is_a_keyboard_interrupt_raised_outside_numba(call: int) -> None:
    assert _outcome("install", call) == "KeyboardInterrupt True"


def test_an_interrupt_still_deferred_when_the_command_ends_is_raised_then() -> None:
    numba_frame: dict[str, object] = {"__name__": "numba.core.serialize"}
    exec("def inside(handler):\n    handler(2, __import__('sys')._getframe())", numba_frame)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt), interrupts.interrupts_deferred_from_numba():
            handler = signal.getsignal(signal.SIGINT)
            assert handler is interrupts.raise_interrupt
            numba_frame["inside"](handler)  # deferred: nothing raised in there
        time.sleep(0.05)  # a re-delivery in flight is dropped, not a second interrupt
    finally:
        signal.signal(signal.SIGINT, previous)


#: a module whose body gets a SIGINT while it is being imported
IMPORTED = """
import signal
signal.raise_signal(signal.SIGINT)  # handled while the import system's frames run
for _ in range(3):
    pass
COMPLETE = True
"""

IMPORTING = """
import contextlib, sys
from usmdrive import interrupts

sys.path.insert(0, sys.argv[2])
deferring = (interrupts.interrupts_deferred_from_numba() if sys.argv[1] == "install"
             else contextlib.nullcontext())
outcome = "none"
try:
    with deferring:
        import interrupted_module
        for _ in range(1000):  # the re-delivery comes a millisecond later
            sum(range(1000))
except BaseException as exc:
    outcome = type(exc).__name__
module = sys.modules.get("interrupted_module")
print(outcome, getattr(module, "COMPLETE", False))
"""


@pytest.mark.parametrize(("handler", "want"), [
    ("default", "KeyboardInterrupt False"),  # Python's own: the import torn in half
    ("install", "KeyboardInterrupt True"),  # after the import, which completes
])
def test_an_interrupt_during_an_import_is_raised_after_it(tmp_path, handler, want) -> None:
    (tmp_path / "interrupted_module.py").write_text(IMPORTED)
    done = subprocess.run([sys.executable, "-c", IMPORTING, handler, str(tmp_path)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split()[-2:] == want.split(), done.stdout + done.stderr
