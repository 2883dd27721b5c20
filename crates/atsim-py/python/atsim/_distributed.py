"""Running calls on threads, a Dask cluster or Ray: the mechanism under :func:`atsim.sweep`
and distributed :func:`atsim.falsify` campaigns.

Each call is one chunk of work that runs in Rust on a worker; its result (or its exception) comes
back in order, so one failed chunk never loses the others. A progress bar shows when tqdm is
installed.
"""

from __future__ import annotations

from typing import Any, Callable, List, Optional, Sequence, Tuple

from ._native import AtsimError


class _Bar:
    """tqdm when installed and wanted, else nothing."""

    def __init__(self, total: int, desc: str, enabled: bool) -> None:
        self._bar = None
        if enabled:
            try:
                from tqdm.auto import tqdm

                self._bar = tqdm(total=total, desc=desc, unit="chunk", leave=False)
            except ImportError:
                pass

    def update(self) -> None:
        if self._bar is not None:
            self._bar.update(1)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


#: The most threads a pool may have (the native pools' limit).
MAX_THREADS = 1024


def check_threads(threads: Any) -> Optional[int]:
    """``threads`` as an int (None: one per core), or a ParameterError naming it: checked before
    any work is shipped, so a bad count raises instead of failing every chunk."""
    import numbers

    from ._native import ParameterError

    if threads is None:
        return None
    if (
        isinstance(threads, bool)
        or not isinstance(threads, numbers.Integral)
        or not 1 <= threads <= MAX_THREADS
    ):
        raise ParameterError(
            f"threads = {threads!r}: must be a whole number at least 1 and at most {MAX_THREADS}"
        )
    return int(threads)


def sweep_error(message: str) -> AtsimError:
    from . import SweepError

    return SweepError(message)


def _dask_client(client: Any) -> Tuple[Any, bool]:
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise sweep_error(
            "backend = 'dask' needs dask[distributed]: pip install 'dask[distributed]'"
        ) from None
    if client is None:
        cluster = LocalCluster(threads_per_worker=1, processes=True, dashboard_address=None)
        return Client(cluster), True
    if isinstance(client, str):
        try:
            return Client(client, timeout="10s"), True
        except (OSError, TimeoutError) as e:
            raise sweep_error(f"cannot reach the Dask scheduler at {client}: {e}") from None
    if getattr(client, "status", "running") != "running":
        raise sweep_error(f"the Dask client is {client.status}: give a running client")
    return client, False


def dask_workers(client: Any) -> int:
    info = client.scheduler_info()
    return max(1, sum(w.get("nthreads", 1) for w in info.get("workers", {}).values()))


def _ray_init(client: Any) -> Any:
    if client is not None and not isinstance(client, str):
        # Checked first: with Ray already initialised a bad client would be silently ignored.
        raise sweep_error("backend = 'ray': client must be None or a Ray address")
    try:
        import ray
    except ImportError:
        raise sweep_error("backend = 'ray' needs ray: pip install ray") from None
    if not ray.is_initialized():
        try:
            if client is None:
                ray.init(include_dashboard=False, log_to_driver=False)
            else:
                ray.init(address=client, include_dashboard=False, log_to_driver=False)
        except (ConnectionError, RuntimeError, TimeoutError, ValueError) as e:
            raise sweep_error(f"cannot start or reach Ray at {client or 'local'}: {e}") from None
    return ray


class Session:
    """A backend opened once for a sweep or campaign: the Dask client (made here when not
    given, and closed at the end), or Ray (initialised when not yet)."""

    def __init__(self, backend: str, client: Any = None) -> None:
        if backend not in ("threads", "dask", "ray"):
            raise sweep_error(f"backend = '{backend}': must be threads, dask or ray")
        self.backend = backend
        self.client = None
        self.owned = False
        self.ray = None
        if backend == "dask":
            self.client, self.owned = _dask_client(client)
        elif backend == "ray":
            self.ray = _ray_init(client)

    def workers(self) -> int:
        """The number of worker threads (for chunking)."""
        import os

        if self.backend == "dask":
            return dask_workers(self.client)
        if self.backend == "ray":
            return max(1, int(self.ray.cluster_resources().get("CPU", 1)))
        return os.cpu_count() or 1

    def close(self) -> None:
        if self.owned:
            _close_dask(self.client)
            self.owned = False

    def __enter__(self) -> "Session":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def _close_dask(c: Any) -> None:
    cluster = getattr(c, "cluster", None)
    c.close()
    if cluster is not None:
        cluster.close()


def map_calls(
    fn: Callable[..., Any],
    args: Sequence[Tuple[Any, ...]],
    session: Session,
    desc: str = "atsim",
    progress: bool = True,
    shared: Optional[Tuple[int, Any]] = None,
) -> List[Any]:
    """``[fn(*a) for a in args]`` on ``backend``; a failed call's entry is its exception.

    ``shared = (position, value)``: an argument common to every call (the base car), sent to the
    workers once and put at ``position`` of each call's arguments.
    """
    n = len(args)
    out: List[Any] = [None] * n
    bar = _Bar(n, desc, progress)

    def full(a: Tuple[Any, ...], value: Any) -> Tuple[Any, ...]:
        if shared is None:
            return a
        i = shared[0]
        return a[:i] + (value,) + a[i:]

    backend = session.backend
    try:
        if backend == "threads":
            value = shared[1] if shared else None
            for i, a in enumerate(args):
                try:
                    out[i] = fn(*full(a, value))
                except Exception as e:  # noqa: BLE001 - the row keeps its error
                    out[i] = e
                bar.update()
        elif backend == "dask":
            from distributed import as_completed

            c = session.client
            # A random key (hash=False): a content-hashed key is shared with every other client
            # of the cluster that scatters the same car, and one client's release of it can
            # race another's use ("lost data", FutureCancelledError).
            value = c.scatter(shared[1], broadcast=True, hash=False) if shared else None
            futures = [c.submit(fn, *full(a, value), pure=False) for a in args]
            index = {f.key: i for i, f in enumerate(futures)}
            for f in as_completed(futures):
                i = index[f.key]
                try:
                    out[i] = f.result()
                except Exception as e:  # noqa: BLE001
                    out[i] = e
                bar.update()
        else:
            ray = session.ray
            remote = ray.remote(num_cpus=1)(fn)
            value = ray.put(shared[1]) if shared else None
            refs = [remote.remote(*full(a, value)) for a in args]
            index = {r: i for i, r in enumerate(refs)}
            pending = list(refs)
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                for r in done:
                    try:
                        out[index[r]] = ray.get(r)
                    except Exception as e:  # noqa: BLE001
                        out[index[r]] = e
                    bar.update()
    finally:
        bar.close()
    return out
