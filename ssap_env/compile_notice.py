"""One line when compiling takes a while: what is compiling, and that it happens once per machine.

numba compiles a kernel on its first call and caches it on disk; later processes load it
in milliseconds. The first run on a machine pays seconds to a minute, and a progress bar
would sit still meanwhile. :func:`ensure_compiled` compiles (or loads) a kernel for the
types of the arguments it is about to get, inside :func:`compile_notice`, which prints one
line to stderr if that takes longer than :data:`NOTICE_AFTER_S` (loading from the cache
never does). :class:`FirstCall` does it on the first call of an object's kernel attribute
and then gets out of the way, so later calls pay nothing.
"""

from __future__ import annotations

import contextlib
import sys
import threading
from collections.abc import Iterator
from typing import Any

import numba

__all__ = ["NOTICE_AFTER_S", "compile_notice", "ensure_compiled", "FirstCall"]

#: seconds after which a first call that is still running is announced
NOTICE_AFTER_S = 2.0
_said: set[str] = set()
_lock = threading.Lock()


def _say(what: str) -> None:
    with _lock:
        if what in _said:
            return
        _said.add(what)
    print(f"ssap: compiling {what} for this machine (numba); this happens once, later runs load it from "
          f"numba's cache", file=sys.stderr, flush=True)


@contextlib.contextmanager
def compile_notice(what: str, after_s: float = NOTICE_AFTER_S) -> Iterator[None]:
    """Print one line (once per ``what`` and process) if the block is still running after ``after_s`` seconds.

    A timer thread does the printing: numba's compiler gives the interpreter lock up
    regularly, so the line comes while the compiling goes on.
    """
    done = threading.Event()

    def watch() -> None:
        if not done.wait(after_s):
            _say(what)

    watcher = threading.Thread(target=watch, name="ssap-compile-notice", daemon=True)
    watcher.start()
    try:
        yield
    finally:
        done.set()


def ensure_compiled(kernel: Any, args: tuple[Any, ...], what: str) -> None:
    """Compile ``kernel`` (a numba dispatcher) for the types of ``args``, or load it from the cache.

    Inside :func:`compile_notice` of ``what``: only the compiling is timed, not the call that follows.
    Anything else (a plain Python callable) is left alone.
    """
    if not hasattr(kernel, "compile"):
        return
    with compile_notice(what):
        kernel.compile(tuple(numba.typeof(a) for a in args))  # type: ignore[no-untyped-call]


class FirstCall:
    """Stands in for ``owner.<attr>`` until the first call, which compiles ``kernel`` announced, then calls it.

    The first call puts ``kernel`` itself back on ``owner``, so every later call goes to it directly.
    """

    def __init__(self, owner: Any, attr: str, kernel: Any, what: str) -> None:
        self.owner, self.attr, self.kernel, self.what = owner, attr, kernel, what

    def __call__(self, *args: Any) -> Any:
        setattr(self.owner, self.attr, self.kernel)
        ensure_compiled(self.kernel, args, self.what)
        return self.kernel(*args)
