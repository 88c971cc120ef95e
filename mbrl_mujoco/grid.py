"""The benchmark grid: cells (task × model for one backend and profile, seeds in lockstep), what a store says is
left to do, and two executors (a local process pool, Ray) whose workers send episode events back to the driver,
which alone writes the results store.

Resume: a cell whose latest run with the same configuration hash (as this version reads the stored configuration,
`RunRecord.identity_hash`) is `done` is skipped; runs of other configurations (other variants) are left alone.
A `running` run left by a killed driver, and a `failed` run, are deleted with their episodes when the cell starts
again, in the transaction that creates its new run. The cell then runs again from episode 0, or, under
`CheckpointedRunner`, goes on after the last episode its checkpoint holds (reporting the earlier ones again).
`force` redoes every cell the same way.
"""

from __future__ import annotations

import abc
import errno
import multiprocessing as mp
import os
import queue as queue_module
import socket
import threading
import time
from collections import deque
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

from mbrl_mujoco.events import BaseObserver, EpisodeEvent
from mbrl_mujoco.machine import platform_info
from mbrl_mujoco.results import (CellTaken, ResultsStore, StoreError, StoreWriteError, StoreWriter, error_text,
                                 writer_is_alive)

CellRunner = Callable[[Any, list], None]
"""`runner(config, observers)`: runs one cell, reporting to the observers (the loop's `run_cell`)."""


@dataclass(frozen=True)
class Cell:
    """One cell of the grid with its resolved configuration.

    `config` is what the runner receives (the loop's RunConfig); `config_dict` its JSON form as stored, and
    `config_hash` its identity within the cell. `episodes` is the episode count, for progress estimates.
    """

    env: str
    model: str
    backend: str
    profile: str
    config: Any
    config_dict: dict[str, Any]
    config_hash: str
    seeds: tuple[int, ...]
    device: str
    episodes: int

    @property
    def key(self) -> dict[str, str]:
        return {"env": self.env, "model": self.model, "backend": self.backend, "profile": self.profile}

    @property
    def label(self) -> str:
        return f"{self.env}/{self.model}"


# -- what is left to do ------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Schedule:
    """What a store says about a grid: cells to run, cells already done, cells another bench is running, and the
    stale runs of each.

    `replaces[i]` are the run ids that cell `to_run[i]` replaces; they are deleted in the same transaction that
    claims the cell (`ResultsStore.start_run`), so a grid that stops before a cell starts leaves that cell's old
    runs as they were. `leftovers` are unfinished runs of cells that are done anyway (superseded attempts),
    deleted at once.
    """

    to_run: list[Cell]
    done: list[Cell]
    replaces: list[list[int]]
    leftovers: list[int]
    taken: list[Cell] = field(default_factory=list)


def schedule(store: ResultsStore, cells: Sequence[Cell], *, force: bool = False) -> Schedule:
    """Split `cells` into done (a finished run of the same config hash exists), taken (a live process is writing
    one: another bench on this store) and to run, with stale runs to drop.

    A stale run is one of the same cell and hash that is `running` (left by a killed process), `failed`,
    `interrupted`, or, with `force`, `done`. Each cell to run is claimed again as it starts, so that a cell another
    bench took in the meantime is skipped then.
    """
    to_run, done, replaces, leftovers, taken = [], [], [], [], []
    for cell in cells:
        runs = [run for run in store.runs(**cell.key) if run.identity_hash == cell.config_hash]
        if any(run.status == "running" and writer_is_alive(run) for run in runs):
            taken.append(cell)
        elif any(run.status == "done" for run in runs) and not force:
            done.append(cell)
            leftovers.extend(run.id for run in runs if run.status != "done")
        else:
            to_run.append(cell)
            replaces.append([run.id for run in runs])
    return Schedule(to_run=to_run, done=done, replaces=replaces, leftovers=leftovers, taken=taken)


# -- messages from workers to the driver ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Message:
    """What a worker tells the driver about cell `index`: kind ∈ {start, episode, end}.

    `start` carries the worker's platform (`machine.platform_info`, its own threads and, under Ray, its own
    machine); `episode` the EpisodeEvent (with `timing["wall"]` measured in the worker); `end` the error text
    (None when the cell finished) and, for a failure that every cell would meet (a full disk), `stop`: why the
    whole grid stops.
    """

    index: int
    kind: str
    event: EpisodeEvent | None = None
    error: str | None = None
    platform: dict[str, Any] | None = None
    stop: str | None = None
    time: float = field(default_factory=time.time)


class _Forwarder(BaseObserver):
    """The observer a worker hands to the runner: forwards each event to the driver through `put`."""

    def __init__(self, index: int, put: Callable[[Message], None], label: str = ""):
        self.index = index
        self.label = label
        self.put = put
        self.started = False
        self.ended = False
        self._last = time.perf_counter()

    def on_run_start(self, config: dict[str, Any] | None = None, seeds: list[int] | None = None) -> None:
        if not self.started:
            self.started = True
            self._last = time.perf_counter()
            self.put(Message(self.index, "start", platform=platform_info()))

    def on_episode(self, event: EpisodeEvent) -> None:
        self.on_run_start()
        now = time.perf_counter()
        timing = dict(event.timing)
        timing.setdefault("wall", now - self._last)
        self._last = now
        self.put(Message(self.index, "episode", event=replace(event, timing=timing)))

    def on_run_end(self, error: BaseException | None) -> None:
        if isinstance(error, KeyboardInterrupt):
            return  # no 'end': the driver marks the cell 'interrupted', and the next bench goes on with it
        self.on_run_start()
        if not self.ended:
            self.ended = True
            self.put(Message(self.index, "end", error=error_text(error), stop=grid_stop(error, self.label)))


def run_one(index: int, cell: Cell, runner: CellRunner, put: Callable[[Message], None]) -> None:
    """Run one cell in this process, forwarding its events; a failure is reported (and recorded), never raised,
    but for Ctrl-C and a store that refuses a write (the driver's own failure, when the cell runs inline)."""
    forwarder = _Forwarder(index, put, cell.label)
    forwarder.on_run_start()
    try:
        runner(cell.config, [forwarder])
    except (KeyboardInterrupt, StoreError):
        raise
    except BaseException as err:  # noqa: BLE001  every failure of a cell is the cell's result
        forwarder.on_run_end(err)
    else:
        forwarder.on_run_end(None)


def grid_stop(error: BaseException | None, label: str) -> str | None:
    """Why the grid must stop after `error` ended the cell `label`, or None when only that cell failed: a full
    disk (a checkpoint that could not be written) would fail every cell after it the same way."""
    if isinstance(error, OSError) and error.errno in (errno.ENOSPC, errno.EDQUOT):
        where = f" ({error.filename})" if error.filename else ""
        return (f"{label}: a checkpoint could not be written{where}: the disk is full ({error.strerror}); free some "
                "space and run the same command again; the episodes stored so far are intact")
    return None


def default_runner(config: Any, observers: list) -> None:
    """The real cell runner: the loop's `run_cell` (imported here so that workers import it, not the driver)."""
    from mbrl_mujoco.loop import run_cell

    run_cell(config, observers)


@dataclass(frozen=True)
class CheckpointedRunner:
    """The real cell runner with a checkpoint per run in `folder` (bench: beside the store), so that a cell that a
    killed bench left half done goes on after its last finished episode (`loop.Checkpoint`). The files are named by
    the configuration's hash, and resume only under the same code revision and only as `records` (the store's
    `checkpoint_records`, read as the grid starts) has them: the episodes and SHA-256 stored with the episode
    each was saved after. A checkpoint the store does not vouch for is set aside, and its cell starts over."""

    folder: Path
    records: dict[str, tuple[int, str]] = field(default_factory=dict)

    def __call__(self, config: Any, observers: list) -> None:
        from mbrl_mujoco.loop import run_cell

        checkpoint = self.checkpoint(config)
        old = self.folder / f"{checkpoint.name}.pkl"
        if old.exists():  # an earlier release's pickle: never read, since unpickling it could run any code
            checkpoint.set_aside(old, "it is a pickle of an earlier release, which is never read (it could run code)")
        run_cell(config, observers, checkpoint)

    def checkpoint(self, config: Any):
        """The `loop.Checkpoint` of the run of `config`."""
        from mbrl_mujoco.config import config_to_dict
        from mbrl_mujoco.loop import Checkpoint, CheckpointRecord
        from mbrl_mujoco.results import git_revision, hash_config

        digest = hash_config(config_to_dict(config))
        record = self.records.get(digest)
        return Checkpoint(self.folder / digest, f"{digest}@{git_revision()}",
                          record=None if record is None else CheckpointRecord(*record), checked=True)

    def why_not_resumed(self, config: Any) -> str | None:
        """Why the run of `config` starts over from its first episode though the store records a checkpoint of it
        (its file is missing, or another code revision wrote it); None where it resumes or has nothing to resume."""
        checkpoint = self.checkpoint(config)
        if checkpoint.record is None:
            return None
        episodes = checkpoint.record.episodes
        if not checkpoint.file(episodes).exists():
            return f"its checkpoint after episode {episodes}, which the store records, is missing from {self.folder}"
        key = checkpoint.other_key()
        if not isinstance(key, str):
            return None
        digest, _, revision = key.partition("@")
        if digest != checkpoint.name:
            return None
        revision = revision if revision not in ("", "None") else "unknown"  # (written where git said nothing)
        return f"its checkpoint after episode {episodes} is of code revision {revision}"

    def resumes_at(self, config: Any) -> int:
        """The episodes the run of `config` will not run again: those its checkpoint holds, 0 without one (or
        with one that fails a check, which the cell itself will then set aside)."""
        state = self.checkpoint(config).load(set_aside=False)
        return 0 if state is None else state["episodes"]


def set_threads(threads: int) -> None:
    """Limit this process's math libraries to `threads` threads (workers × threads ≈ cores)."""
    for name in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ[name] = str(threads)
    try:
        import torch
    except ImportError:
        return
    torch.set_num_threads(threads)


# -- executors -----------------------------------------------------------------------------------------------------


class Executor(abc.ABC):
    """Runs cells somewhere and hands every worker message to `report`, in the driver process. Each cell is
    `claim`ed just before it is handed to a worker, and skipped when the claim fails (another bench took it)."""

    @abc.abstractmethod
    def run(self, cells: Sequence[Cell], runner: CellRunner, report: Callable[[Message], None],
            claim: Callable[[int], bool]) -> None: ...

    def close(self) -> None:
        """Release what the executor holds beyond one `run` (a Ray head it started); a no-op by default."""


def available_cores() -> int:
    """CPU cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def free_cores(window: float = 0.2) -> int:
    """Cores not busy now: the machine's idle share over `window` seconds (/proc/stat) times its cores, within this
    process's cores, at least 1; without /proc, the cores less the 1-minute load average. Threads beyond the free
    cores only wait for a core, and spinning OpenMP threads then take it from the process that has it."""
    def idle_and_total() -> tuple[int, int]:
        with open("/proc/stat") as f:
            ticks = [int(t) for t in f.readline().split()[1:]]
        return ticks[3] + ticks[4], sum(ticks)  # idle + iowait, everything

    try:
        idle0, total0 = idle_and_total()
        time.sleep(window)
        idle1, total1 = idle_and_total()
        free = round((os.cpu_count() or 1) * (idle1 - idle0) / max(1, total1 - total0))
    except (OSError, ValueError, IndexError):
        try:
            free = available_cores() - int(os.getloadavg()[0])
        except (AttributeError, OSError):
            free = available_cores()
    return max(1, min(available_cores(), free))


def default_workers(n_cells: int, device: str, cores: int | None = None) -> int:
    """Worker processes for a local grid: one per core (the seeds batch inside a cell), one in all on a GPU."""
    cores = cores or available_cores()
    if device.startswith("cuda"):
        return 1  # cells on one GPU would contend for its memory; the seed batch already fills it
    return max(1, min(n_cells, cores))


class InlineExecutor(Executor):
    """Runs the cells one after another in the driver process itself (`--workers 0`): no isolation, but a debugger
    and a profiler see everything. A cell's failure is still recorded and the grid goes on."""

    def __init__(self, threads: int):
        self.threads = threads

    def run(self, cells: Sequence[Cell], runner: CellRunner, report: Callable[[Message], None],
            claim: Callable[[int], bool]) -> None:
        set_threads(self.threads)
        for index, cell in enumerate(cells):
            if claim(index):
                run_one(index, cell, runner, report)


class LocalExecutor(Executor):
    """A pool of `workers` processes on this machine (spawned; `threads` torch threads each), kept for the whole
    grid so that imports are paid once per worker, not once per cell. The driver hands each idle worker its next
    cell through the worker's own inbox, so it always knows which cell a worker holds; events come back through
    one multiprocessing queue. A worker whose process dies (killed, out of memory) has its cell recorded as failed
    with the exit code and is replaced; a worker notices a dead driver and exits."""

    def __init__(self, workers: int, threads: int):
        if workers < 1:
            raise ValueError(f"--workers must be at least 1, got {workers}")
        if threads < 1:
            raise ValueError(f"threads per worker must be at least 1, got {threads}")
        self.workers = workers
        self.threads = threads

    def run(self, cells: Sequence[Cell], runner: CellRunner, report: Callable[[Message], None],
            claim: Callable[[int], bool]) -> None:
        ctx = mp.get_context("spawn")  # torch and mujoco are not fork-safe once threads exist
        messages = ctx.Queue()
        pending = deque(enumerate(cells))
        pool: list[_Worker] = []
        ended: set[int] = set()

        def handle(message: Message) -> None:
            if message.kind == "end":
                ended.add(message.index)
                for worker in pool:
                    if worker.cell == message.index:
                        worker.cell = None
            report(message)

        def spawn() -> None:
            inbox = ctx.Queue()
            process = ctx.Process(target=_local_worker, args=(inbox, messages, runner, self.threads, os.getpid()),
                                  name="mbrl-mujoco-worker", daemon=True)
            process.start()
            pool.append(_Worker(process, inbox))

        try:
            for _ in range(min(self.workers, len(pending))):
                spawn()
            while pending or any(worker.cell is not None for worker in pool):
                for worker in pool:
                    while worker.cell is None and pending and worker.process.is_alive():
                        index, cell = pending.popleft()
                        if claim(index):
                            worker.cell = index
                            worker.inbox.put((index, cell))
                try:
                    handle(messages.get(timeout=0.2))
                except queue_module.Empty:
                    pass
                for worker in list(pool):
                    if worker.process.is_alive():
                        continue
                    worker.process.join()
                    _drain(messages, handle)  # its last messages may still be in the pipe
                    pool.remove(worker)
                    if worker.cell is not None and worker.cell not in ended:
                        handle(Message(worker.cell, "end", error=f"worker process died (exit code "
                                                                 f"{worker.process.exitcode}) before the cell finished"))
                    if pending:
                        spawn()
            for worker in pool:
                worker.inbox.put(None)
            for worker in pool:
                worker.process.join(timeout=30)
        finally:
            for worker in pool:
                if worker.process.is_alive():
                    worker.process.terminate()
            for worker in pool:
                worker.process.join(timeout=5)


@dataclass
class _Worker:
    process: Any
    inbox: Any
    cell: int | None = None
    """Index of the cell this worker holds, None while idle."""


def _drain(messages, handle: Callable[[Message], None]) -> None:
    while True:
        try:
            handle(messages.get(timeout=0.05))
        except queue_module.Empty:
            return


def _local_worker(inbox, messages, runner: CellRunner, threads: int, driver_pid: int) -> None:
    _exit_with_driver(driver_pid)
    set_threads(threads)
    try:
        while (item := inbox.get()) is not None:
            index, cell = item
            run_one(index, cell, runner, messages.put)
    except KeyboardInterrupt:
        pass
    messages.close()
    messages.join_thread()  # flush before the process exits, so the driver sees the last messages


def _exit_with_driver(driver_pid: int) -> None:
    """Exit this worker when the driver dies (e.g. SIGKILL, which leaves no chance to stop the workers)."""

    def watch() -> None:
        while True:
            if os.getppid() != driver_pid:
                os._exit(3)
            time.sleep(0.5)

    threading.Thread(target=watch, name="driver-watch", daemon=True).start()


class RayExecutor(Executor):
    """Each cell a Ray task (`num_cpus` = `threads`, `num_gpus` = 1 when the cell's device is cuda).

    Episodes stream back to the driver through a Ray queue actor as they finish, so the driver commits each one as
    it happens, as with the local executor; an interrupted driver loses only the episodes in flight, and its cells,
    left `running`, restart on the next run. `address` joins an existing cluster ("auto" or host:port); without it
    (and without a Ray already initialised in this process) a local head is started, bound to 127.0.0.1, dashboard off.
    """

    def __init__(self, address: str | None, threads: int = 1, num_cpus: int | None = None):
        """Connects to (or starts) Ray at once, so that a wrong address fails before any work; `close` leaves it.

        A local head whose processes (or this driver) listen on any address but loopback is shut down again, with a
        RuntimeError naming what listened where: a Ray port runs code for whoever reaches it (with the cluster's
        token, where Ray asks for one)."""
        self.threads = threads
        self.ray = ray = import_ray()
        self.started_here = False
        if not ray.is_initialized():
            if address and address != "auto":
                _check_reachable(address)
            before = set() if address else _listening_sockets()
            try:
                if address:
                    _init_keeping_loopback(ray, address=address, log_to_driver=False)
                else:
                    _init_keeping_loopback(ray, num_cpus=num_cpus, include_dashboard=False,
                                           _node_ip_address="127.0.0.1", log_to_driver=False)
            except Exception as err:  # noqa: BLE001  Ray raises several kinds; all mean "no cluster"
                where = f"the Ray cluster at {address}" if address else "a local Ray head"
                raise RuntimeError(f"cannot start or reach {where}: {type(err).__name__}: {err}") from err
            self.started_here = True
            exposed = [] if address else _beyond_loopback(_listening_sockets() - before)
            if exposed:
                self.close()
                raise RuntimeError(
                    f"the local Ray head listened beyond this machine ({'; '.join(exposed)}), where a Ray port runs "
                    "code for whoever reaches it, so it was shut down; use --executor local, or a Ray cluster on a "
                    "private network joined with --ray-address")

    def close(self) -> None:
        """Shut down the Ray head this executor started (one it joined, or found running, stays up)."""
        if self.started_here:
            self.ray.shutdown()
            self.started_here = False

    def run(self, cells: Sequence[Cell], runner: CellRunner, report: Callable[[Message], None],
            claim: Callable[[int], bool]) -> None:
        """Cells are submitted as the cluster has room for them (its CPUs / `threads` at a time), each claimed
        just before, so that a bench beside this one can take the cells not yet submitted."""
        ray = self.ray
        from ray.util.queue import Empty, Queue

        messages = Queue(actor_options={"num_cpus": 0})
        task = ray.remote(_ray_worker)
        room = max(1, int(ray.cluster_resources().get("CPU", 1)) // self.threads)
        pending = deque(enumerate(cells))
        refs = {}

        def submit() -> None:
            while pending and len(refs) < room:
                index, cell = pending.popleft()
                if claim(index):
                    gpus = 1 if cell.device.startswith("cuda") else 0
                    ref = task.options(num_cpus=self.threads, num_gpus=gpus, max_retries=0).remote(
                        index, cell, runner, messages, self.threads
                    )
                    refs[ref] = index

        ended: set[int] = set()

        def handle(message: Message) -> None:
            if message.kind == "end":
                ended.add(message.index)
            report(message)

        try:
            submit()
            while refs:
                try:
                    handle(messages.get(timeout=0.2))
                except Empty:
                    pass
                finished, _ = ray.wait(list(refs), num_returns=len(refs), timeout=0)
                for ref in finished:
                    index = refs.pop(ref)
                    while True:  # what the task put before returning
                        try:
                            handle(messages.get(timeout=0.05))
                        except Empty:
                            break
                    if index not in ended:
                        try:
                            ray.get(ref)
                            error = "the Ray task returned without reporting the end of its cell"
                        except Exception as err:  # noqa: BLE001  a lost worker or node
                            error = f"Ray task failed: {type(err).__name__}: {err}"
                        handle(Message(index, "end", error=error))
                submit()
        finally:
            for ref in refs:
                ray.cancel(ref, force=True)
            ray.kill(messages.actor)


def _init_keeping_loopback(ray, **options) -> None:
    """`ray.init(**options)`, with 127.0.0.1 kept as 127.0.0.1 as this node's address and as the cluster's.

    Ray replaces a loopback address (127.0.0.1, localhost, ::1) by this machine's external one unless multi-node
    clusters are switched off (ray/_private/services.py: resolve_ip_for_localhost, get_node_ip_address; the switch
    is ray_constants.ENABLE_RAY_CLUSTER, read from RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER on import). Its servers (the
    GCS, the raylet, each worker's, the agents) listen on 127.0.0.1 alone only when that is their node's address, on
    every interface otherwise: a head started with `_node_ip_address="127.0.0.1"` listened everywhere, and a
    cluster on loopback could not be joined. So the switch is off while Ray starts or joins; the processes it
    starts are given the node's address. A Ray without the switch is started as it is (the local head's sockets
    are checked after)."""
    constants = getattr(getattr(ray, "_private", None), "ray_constants", None)
    if not hasattr(constants, "ENABLE_RAY_CLUSTER"):
        ray.init(**options)
        return
    saved, constants.ENABLE_RAY_CLUSTER = constants.ENABLE_RAY_CLUSTER, False
    try:
        ray.init(**options)
    finally:
        constants.ENABLE_RAY_CLUSTER = saved


def _listening_sockets() -> set[tuple[str, int, str, int]]:
    """(process name, pid, address, port) of each socket that this process or a descendant listens on: TCP in
    LISTEN, UDP bound and not connected. The processes of a local Ray head are all descendants of its driver."""
    try:
        import psutil  # Ray ships it (ray/thirdparty_files)
    except ImportError as err:
        raise RuntimeError("cannot check what a local Ray head listens on without psutil: pip install psutil") from err
    me = psutil.Process()
    found = set()
    for process in (me, *me.children(recursive=True)):
        try:
            name, sockets = process.name(), process.net_connections(kind="inet")
        except psutil.Error:  # ended meanwhile
            continue
        for sock in sockets:
            if sock.status == psutil.CONN_LISTEN or (sock.type == socket.SOCK_DGRAM and not sock.raddr):
                found.add((name, process.pid, sock.laddr.ip, sock.laddr.port))
    return found


def _beyond_loopback(sockets: Iterable[tuple[str, int, str, int]]) -> list[str]:
    """'name (pid N) listens on ADDRESS:PORT' for each of `sockets` on an address other than loopback: 127.0.0.0/8
    (also as an IPv4-mapped IPv6 address, ::ffff:127.0.0.1, as gRPC's dual-stack sockets bound to it show) or ::1."""
    import ipaddress

    exposed = []
    for name, pid, ip, port in sorted(sockets):
        address = ipaddress.ip_address(ip.split("%")[0])
        if not (getattr(address, "ipv4_mapped", None) or address).is_loopback:
            shown = f"[{ip}]" if address.version == 6 else ip
            exposed.append(f"{name} (pid {pid}) listens on {shown}:{port}")
    return exposed


def _check_reachable(address: str, timeout: float = 5.0) -> None:
    """Fail fast on a Ray address nobody listens on (Ray itself waits minutes for its GCS before giving up)."""
    host, _, port = address.removeprefix("ray://").rpartition(":")
    if not host or not port.isdigit():
        raise RuntimeError(f"--ray-address {address!r} is not 'auto', host:port or ray://host:port")
    try:
        socket.create_connection((host, int(port)), timeout=timeout).close()
    except OSError as err:
        raise RuntimeError(f"cannot reach the Ray cluster at {address}: {err}; is its head running "
                           f"(`ray start --head`)?") from err


def _ray_worker(index: int, cell: Cell, runner: CellRunner, messages, threads: int) -> None:
    set_threads(threads)
    run_one(index, cell, runner, messages.put)


def import_ray():
    """Ray, imported on demand: it is an optional extra."""
    try:
        import ray
    except ImportError as err:
        raise RuntimeError(
            "--executor ray needs Ray, an optional extra: pip install 'mbrl-mujoco[ray]' (or pip install ray)"
        ) from err
    return ray


# -- the driver ----------------------------------------------------------------------------------------------------


@dataclass
class CellOutcome:
    """How one cell of this grid run ended."""

    cell: Cell
    status: str  # done, failed, skipped (finished earlier), taken (by another bench), or interrupted
    episodes: int = 0
    seconds: float = 0.0
    error: str | None = None


class Driver:
    """Claims cells and receives worker messages, writing both to the store (the only writer), tracking progress."""

    def __init__(self, store: ResultsStore, cells: Sequence[Cell], progress: Any | None = None,
                 replaces: Sequence[Sequence[int]] | None = None):
        self.store = store
        self.cells = list(cells)
        self.replaces = [list(r) for r in replaces] if replaces is not None else [[] for _ in self.cells]
        self.progress = progress
        self.writers: dict[int, StoreWriter] = {}
        self.outcomes = {i: CellOutcome(cell, "interrupted") for i, cell in enumerate(self.cells)}
        self._started: dict[int, float] = {}

    def claim(self, index: int) -> bool:
        """Claim cell `index` for this bench, creating its run (`ResultsStore.start_run`); False when another bench
        has taken or finished it since the schedule was read."""
        cell = self.cells[index]
        writer = StoreWriter(
            self.store, cell.config_dict, cell.seeds, cell=cell.key, config_hash=cell.config_hash,
            device=cell.device, replaces=self.replaces[index], claim=True,
        )
        try:
            writer.on_run_start()
        except CellTaken as err:
            self.outcomes[index] = CellOutcome(cell, "taken", error=str(err))
            if self.progress:
                self.progress.cell_taken(cell)
            return False
        self.writers[index] = writer
        self._started[index] = time.perf_counter()
        if self.progress:
            self.progress.cell_started(cell)
        return True

    def stop(self, *, interrupted: bool, error: str | None = None) -> None:
        """Close the runs still open when the grid stops early: 'interrupted' (Ctrl-C), or failed with `error` (the
        store refused a write; a store that refuses this too leaves them 'running', for the next bench to redo)."""
        for index, writer in self.writers.items():
            writer.on_run_end(error, interrupted=interrupted)
            self.outcomes[index].status = "interrupted" if interrupted else "failed"
            self.outcomes[index].error = error
        self.writers.clear()

    def report(self, message: Message) -> None:
        index, cell = message.index, self.cells[message.index]
        outcome = self.outcomes[index]
        if message.kind == "start":  # the cell's run was created when it was claimed, with the driver's platform
            if message.platform is not None:
                self.writers[index].on_platform(message.platform)
        elif message.kind == "episode":
            self.writers[index].on_episode(message.event)
            outcome.episodes += 1
            if self.progress:
                self.progress.episode_done(cell, replayed=message.event.replayed)
        elif message.kind == "end":
            self.writers.pop(index).on_run_end(message.error)
            outcome.status = "failed" if message.error is not None else "done"
            outcome.error = message.error
            outcome.seconds = time.perf_counter() - self._started.pop(index)
            if message.stop is not None:
                raise StoreWriteError(message.stop)  # as a write the store refused: the grid stops here
            if self.progress:
                self.progress.cell_ended(cell, outcome)
        else:
            raise ValueError(f"unknown worker message kind {message.kind!r}")


def run_grid(
    store: ResultsStore,
    cells: Sequence[Cell],
    executor: Executor,
    *,
    runner: CellRunner = default_runner,
    force: bool = False,
    progress_factory: Callable[[Schedule], Any] | None = None,
) -> list[CellOutcome]:
    """Run what `store` says is left of `cells` on `executor`; returns one outcome per cell (skipped ones too)."""
    plan = schedule(store, cells, force=force)
    store.delete_runs(plan.leftovers)
    progress = progress_factory(plan) if progress_factory else None
    driver = Driver(store, plan.to_run, progress, plan.replaces)
    try:
        if plan.to_run:
            executor.run(plan.to_run, runner, driver.report, driver.claim)
    except KeyboardInterrupt:
        driver.stop(interrupted=True)
        raise
    except StoreError as err:
        driver.stop(interrupted=False, error=str(err))
        raise
    finally:
        if progress:
            progress.close()
    skipped = [CellOutcome(cell, "skipped") for cell in plan.done]
    taken = [CellOutcome(cell, "taken") for cell in plan.taken]
    return skipped + taken + [driver.outcomes[i] for i in range(len(plan.to_run))]


def make_cells(
    envs: Iterable[str],
    models: Iterable[str],
    resolve: Callable[[str, str], Cell],
) -> list[Cell]:
    """Every (env, model) cell, resolved; models vary fastest so that a task's models finish together."""
    return [resolve(env, model) for env in envs for model in models]
