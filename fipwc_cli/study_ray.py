"""``mc.backend=ray``: a study's chunks as Ray tasks, on a local Ray instance or a running Ray cluster.

The driver (the ``fipwc mc`` process) holds the study's lock, sends each chunk still to do as a task
(:func:`fipwc_cli.study_chunks.remote_chunk`: it builds the scenario and controller once per Ray worker and
returns the chunk's rows and CPU seconds) and writes every part itself as the results come back, so the Ray
workers need no shared file system, only fipwc installed (the same version: the rows are checked against the
study's schema and run range when the part is written and again when the study is assembled).

* ``mc.ray_address=null`` (default): a local instance with ``mc.workers`` CPUs, started and stopped here;
  ``auto`` or ``ray://host:10001``: a running cluster (``ray.init(address=...)``), which is left running.
* One CPU per task (``num_cpus=1``), each task's torch and numba pools one thread.
* A first Ctrl-C cancels the tasks not started, keeps the results of those that finish, then stops
  (:class:`fipwc_cli.errors.Interrupted`); ``--resume`` continues.
"""

from __future__ import annotations

from collections.abc import Callable

from fipwc_cli.errors import FipwcError, UserError
from fipwc_cli.results.code_version import code_version
from fipwc_cli.study_chunks import remote_chunk


def _reachable(address: str) -> str | None:
    """Why nothing answers at ``host:port`` (or ``ray://host:port``), None if a TCP connection opens (or the
    address is ``auto``, which Ray resolves itself). Ray's own connect retries for minutes before it gives up."""
    import socket

    hostport = address.split("://", 1)[-1]
    host, sep, port = hostport.rpartition(":")
    if address == "auto" or not sep or not port.isdigit():
        return None
    try:
        socket.create_connection((host, int(port)), timeout=5).close()
    except OSError as e:
        return e.strerror or type(e).__name__
    return None


def _init(address: str | None, workers: int):
    try:
        import ray
    except ImportError:
        raise UserError("mc.backend=ray needs Ray, which is not installed: pip install 'ray==2.61.0' (or the "
                        "project's dev extra), or use mc.backend=local") from None
    if ray.is_initialized():
        return ray, False
    import logging

    kw = dict(logging_level=logging.WARNING, log_to_driver=False)
    why = _reachable(address) if address else None
    if why:
        raise UserError(f"mc.ray_address={address!r}: no Ray cluster answers there ({why}); start one "
                        f"(`ray start --head`) or pass mc.ray_address=null for a local instance")
    try:
        if address:
            ray.init(address=address, **kw)
        else:
            ray.init(num_cpus=workers, include_dashboard=False, **kw)
    except ConnectionError as e:
        raise UserError(f"mc.ray_address={address!r}: no Ray cluster answers there ({e}); start one "
                        f"(`ray start --head`) or pass mc.ray_address=null for a local instance") from None
    return ray, True


def _result(ray, ref):
    """A task's result; a fipwc error raised in the task is raised here as itself (one line)."""
    try:
        return ray.get(ref)
    except ray.exceptions.RayTaskError as e:
        cause = getattr(e, "cause", None)
        if isinstance(cause, FipwcError):
            raise cause from None
        raise


def run_ray(cfg_yaml: str, spec, todo: list[int], address: str | None, workers: int, sig: dict,
            on_result: Callable, stop: Callable[[], None]) -> None:
    """Run chunks ``todo`` of ``spec`` as Ray tasks; ``on_result(c, rows, cpu_s)`` on the driver as each ends."""
    ray, started = _init(address, workers)
    try:
        task = ray.remote(num_cpus=1, max_retries=2)(remote_chunk)
        code = code_version()  # every worker must run it (remote_chunk refuses otherwise)
        pending = {task.remote(cfg_yaml, spec, c, 1, code): c for c in todo}
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1, timeout=0.5)
            for ref in done:
                pending.pop(ref)
                on_result(*_result(ray, ref))
            if sig["hit"] and pending:
                for ref in pending:
                    ray.cancel(ref)
                for ref in list(pending):
                    try:
                        on_result(*_result(ray, ref))
                    except (ray.exceptions.TaskCancelledError, ray.exceptions.RayTaskError):
                        pass
                stop()
    finally:
        if started:
            ray.shutdown()
