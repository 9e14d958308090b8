"""The process pool of the heavy queries: libigl's queries hold the GIL, so large
query sets are split over the cores in forked worker processes writing into a
shared mapping (:func:`forked_fill`), with the worker count from the cores not
already busy (:func:`process_workers`)."""

from __future__ import annotations

import os
import sys
import numpy as np


def n_workers() -> int:
    env = os.environ.get("CARDIOMESH_THREADS")
    if env:
        try:
            return max(1, int(env))
        except ValueError:
            pass
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover
        return max(1, os.cpu_count() or 1)


def _own_running() -> int:
    """Threads of this process in state R (the reader itself among them)."""
    n = 0
    for task in os.listdir("/proc/self/task"):
        try:
            with open(f"/proc/self/task/{task}/stat") as fh:
                n += fh.read().rsplit(")", 1)[1].split()[0] == "R"
        except (OSError, IndexError):
            pass
    return max(1, n)


def _running_others(samples: int = 5) -> int | None:
    """Runnable tasks of other processes right now (Linux ``/proc/loadavg`` minus
    this process's running threads; the median of a few samples 1 ms apart), or
    None where that is not available."""
    import time

    counts = []
    try:
        for k in range(samples):
            if k:
                time.sleep(0.001)
            with open("/proc/loadavg") as fh:
                total = int(fh.read().split()[3].split("/")[0])
            counts.append(total - _own_running())
    except (OSError, ValueError, IndexError):
        return None
    return max(0, sorted(counts)[len(counts) // 2])


def process_workers() -> int:
    """Forked workers for a split of libigl queries: ``CARDIOMESH_THREADS`` if set,
    else the cores that are idle now (at least 1).

    "Idle now" is the number of cores minus the other tasks runnable at this
    moment (``/proc/loadavg``); where that is not available, minus the 1-minute
    load average.  The 1-minute average lags: a run right after another
    CPU-bound command (a benchmark loop, a pipeline) saw a load of ~1 and used
    one core although the second was idle.  A split onto a busy core only adds
    fork and result-copy costs: the thickness command at 100k triangles on 2
    cores with one kept busy took 1.53 s split vs 1.22 s in one process
    (medians of 5)."""
    n = n_workers()
    if os.environ.get("CARDIOMESH_THREADS"):
        return min(n, MAX_WORKERS)
    others = _running_others()
    if others is not None:
        return max(1, min(n, n - others, MAX_WORKERS))
    try:
        load = os.getloadavg()[0]
    except (AttributeError, OSError):  # pragma: no cover
        return min(n, MAX_WORKERS)
    return max(1, min(n, int(n - load + 0.5), MAX_WORKERS))


#: shares whose forked child failed in the last :func:`forked_fill` (recomputed in the
#: parent: the values stay right, only the time is lost; tests assert 0)
LAST_FAILED_SHARES = 0
#: at most this many processes for a split (beyond, fork and copy costs dominate)
MAX_WORKERS = 8


def forked_fill(total: int, width: int, shares: list, run) -> np.ndarray:
    """A (total, width) float64 array filled by ``run(share, out)`` for each share: the
    first share here, each other one in a forked child writing into a shared anonymous
    mapping (no pickling, no pool; children leave by ``os._exit``).  A share whose child
    fails (or that cannot fork; every share without ``os.fork``) is computed here
    (``LAST_FAILED_SHARES`` counts the failed children).  libigl's queries hold the
    GIL, so this is how they use several cores; each query is independent, so the values
    are those of one process."""
    import mmap

    buf = mmap.mmap(-1, max(8, 8 * total * width))  # MAP_SHARED: the children's writes are seen here
    out = np.frombuffer(buf, np.float64, total * width).reshape(total, width)
    global LAST_FAILED_SHARES
    children: list[tuple[int, object]] = []
    can_fork = hasattr(os, "fork")
    here = list(shares if not can_fork else shares[:1])
    try:
        for share in (shares[1:] if can_fork else []):
            try:
                pid = os.fork()
            except OSError:  # no process to spare: this share here too
                here.append(share)
                continue
            if pid == 0:  # child: compute, write, leave without the parent's clean-up
                code = 1
                try:
                    run(share, out)
                    code = 0
                finally:
                    os._exit(code)
            children.append((pid, share))
        for share in here:
            run(share, out)
    finally:
        failed = [share for pid, share in children if os.waitstatus_to_exitcode(os.waitpid(pid, 0)[1]) != 0]
    LAST_FAILED_SHARES = len(failed)
    for share in failed:  # a child died (e.g. out of memory): its share again, here
        run(share, out)
    result = out.copy()
    del out
    buf.close()
    return result


class ChildCrashed(RuntimeError):
    """The forked child of :func:`run_isolated` died by a signal (a crash in a C library)."""

    def __init__(self, signal_name: str):
        super().__init__(f"killed by {signal_name}")
        self.signal_name = signal_name


def run_isolated(fn, *args, on_output=None, **kwargs):
    """``fn(*args, **kwargs)`` in a forked child, its result (or exception) pickled back
    through a pipe: a C library that crashes the process (gmsh segfaults on some sliver
    surfaces) raises :class:`ChildCrashed` here instead of killing the command.  Without
    ``os.fork`` it is a plain call.

    ``on_output``: a function called here with each line the child writes to its
    standard output (file descriptor 1, C libraries included), as it comes: how a
    library's own progress messages reach the parent's progress display."""
    if not hasattr(os, "fork"):  # pragma: no cover
        return fn(*args, **kwargs)
    import pickle
    import signal

    r, w = os.pipe()
    lr, lw = os.pipe() if on_output is not None else (None, None)
    pid = os.fork()
    if pid == 0:  # child: run, send, leave without the parent's clean-up
        os.close(r)
        if lw is not None:
            os.close(lr)
            sys.stdout.flush()
            os.dup2(lw, 1)
            os.close(lw)
        code = 0
        try:
            try:
                payload = pickle.dumps((True, fn(*args, **kwargs)), protocol=pickle.HIGHEST_PROTOCOL)
            except BaseException as exc:  # noqa: BLE001 - handed to the parent
                code = 1
                try:
                    payload = pickle.dumps((False, exc), protocol=pickle.HIGHEST_PROTOCOL)
                except Exception:
                    payload = pickle.dumps((False, RuntimeError(f"{type(exc).__name__}: {exc}")))
            with os.fdopen(w, "wb") as fh:
                fh.write(payload)
        finally:
            try:
                sys.stdout.flush()
            finally:
                os._exit(code)
    os.close(w)
    if lw is not None:
        os.close(lw)  # the child's end only: else the lines never reach their end
    try:
        data = _read_result(r, lr, on_output)
    finally:
        _, status = os.waitpid(pid, 0)
    if os.WIFSIGNALED(status):
        try:
            name = signal.Signals(os.WTERMSIG(status)).name
        except ValueError:
            name = f"signal {os.WTERMSIG(status)}"
        raise ChildCrashed(name)
    if not data:
        raise ChildCrashed(f"exit status {os.waitstatus_to_exitcode(status)}")
    ok, value = pickle.loads(data)
    if ok:
        return value
    raise value


def _read_result(r: int, lr: int | None, on_output) -> bytes:
    """The child's pickled result from ``r``; meanwhile its output lines from ``lr``,
    each handed to ``on_output`` (a failing callback is ignored: progress only)."""
    if lr is None:
        with os.fdopen(r, "rb") as fh:
            return fh.read()
    import selectors

    chunks, pending = [], b""
    sel = selectors.DefaultSelector()
    sel.register(r, selectors.EVENT_READ, "result")
    sel.register(lr, selectors.EVENT_READ, "lines")
    open_fds = 2
    try:
        while open_fds:
            for key, _ in sel.select():
                block = os.read(key.fd, 1 << 16)
                if not block:
                    sel.unregister(key.fd)
                    os.close(key.fd)
                    open_fds -= 1
                    continue
                if key.data == "result":
                    chunks.append(block)
                    continue
                pending += block
                *lines, pending = pending.split(b"\n")
                for line in lines:
                    try:
                        on_output(line.decode("utf-8", "replace"))
                    except Exception:  # noqa: BLE001 - a progress display must not fail the work
                        pass
    finally:
        sel.close()
    return b"".join(chunks)

def ranges(n: int, workers: int) -> list[tuple[int, int]]:
    b = np.linspace(0, n, workers + 1).astype(np.int64)
    return [(int(b[i]), int(b[i + 1])) for i in range(workers) if b[i + 1] > b[i]]
