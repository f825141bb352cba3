"""The ``--workers`` option of the long commands: numba (and torch) thread counts."""

from __future__ import annotations

import argparse
import contextlib
from collections.abc import Iterator

import numba

__all__ = ["add_workers_argument", "check_workers", "max_workers", "parallel_workers"]


def max_workers() -> int:
    """NUMBA_NUM_THREADS (default: the cores): numba cannot run more threads than its pool holds."""
    return int(numba.config.NUMBA_NUM_THREADS)  # type: ignore[attr-defined]  # set by numba at import


def add_workers_argument(parser: argparse.ArgumentParser) -> None:
    """The ``--workers N`` option (default: every core numba may use)."""
    parser.add_argument("--workers", type=int, default=None, metavar="N",
                        help=f"parallel worker threads, 1 to NUMBA_NUM_THREADS (default all, {max_workers()} "
                             "here); results do not depend on it")


def check_workers(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """Fill in the default of ``--workers`` and reject values outside [1, NUMBA_NUM_THREADS]."""
    most = max_workers()
    if args.workers is None:
        args.workers = most
    elif not 1 <= args.workers <= most:
        parser.error(f"--workers must be between 1 and {most} (NUMBA_NUM_THREADS), got {args.workers}")


@contextlib.contextmanager
def parallel_workers(n: int, torch_threads: bool = False) -> Iterator[None]:
    """Run the block with ``n`` numba threads (and ``n`` torch threads), restoring the old counts after."""
    old, old_torch = numba.get_num_threads(), None
    if torch_threads:
        import torch

        old_torch = torch.get_num_threads()
        torch.set_num_threads(n)
    numba.set_num_threads(n)
    try:
        yield
    finally:
        numba.set_num_threads(old)
        if old_torch is not None:
            torch.set_num_threads(old_torch)
