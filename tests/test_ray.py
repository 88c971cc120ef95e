"""Ray for real: the local head that `bench` starts listens on loopback only, and `bench --ray-address` runs its
cells on every node of an existing cluster (two nodes on this machine, on loopback) and stores every episode."""

from __future__ import annotations

import ipaddress
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

ray = pytest.importorskip("ray")
pytestmark = pytest.mark.xdist_group("ray")  # one Ray at a time on this machine: its tests share one test worker
import psutil  # noqa: E402  Ray ships it (ray/thirdparty_files), and puts it on the path when imported

from mbrl_mujoco import grid  # noqa: E402
from mbrl_mujoco.cli import main as cli_main  # noqa: E402
from test_bench import bench_args, episodes_of, fake_return, fake_runner, runs_of  # noqa: E402

TESTS = Path(__file__).resolve().parent
RAY = Path(sys.executable).with_name("ray")  # the `ray` command of this environment
NODE_LOG = "MBRL_TEST_NODE_LOG"  # where node_recording_runner writes which node ran each cell


# -- what listens where -------------------------------------------------------------------------------------------


def listening(processes) -> set[tuple[str, int, str, int, str]]:
    """(name, pid, address, port, tcp|udp) of every socket these processes listen on: a TCP socket in LISTEN, a UDP
    socket bound and not connected (it takes datagrams from anyone)."""
    found = set()
    for process in processes:
        try:
            name, sockets = process.name(), process.net_connections(kind="inet")
        except psutil.Error:  # ended meanwhile
            continue
        for sock in sockets:
            udp = sock.type == socket.SOCK_DGRAM
            if sock.status == psutil.CONN_LISTEN or (udp and not sock.raddr):
                found.add((name, process.pid, sock.laddr.ip, sock.laddr.port, "udp" if udp else "tcp"))
    return found


def is_loopback(ip: str) -> bool:
    """127.0.0.0/8, ::1, or 127.x as an IPv4-mapped IPv6 address (how gRPC's dual-stack sockets show 127.0.0.1)."""
    address = ipaddress.ip_address(ip.split("%")[0])
    return (getattr(address, "ipv4_mapped", None) or address).is_loopback


def naming(folder: str) -> set[psutil.Process]:
    """Every process that names `folder` (a Ray temp or session folder) on its command line, with its descendants:
    the GCS, raylet, monitor, dashboard and log monitor, and below each raylet its agents and workers (whose
    command lines Ray rewrites to `ray::...`)."""
    found = set()
    for process in psutil.process_iter():
        try:
            if any(folder in arg for arg in process.cmdline()):
                found |= {process, *process.children(recursive=True)}
        except psutil.Error:  # ended meanwhile, or not ours to read
            continue
    return found


def test_a_local_head_listens_on_loopback_only():
    """The head `bench --executor ray` starts (no --ray-address): no socket of any process it started, nor of this
    driver, listens beyond this machine, where a Ray port would run code for whoever reaches it (and holds the
    cluster's token, where Ray asks for one; Ray before 2.52 asks nothing)."""
    me = psutil.Process()
    before, earlier = listening([me]), set(me.children(recursive=True))  # earlier: e.g. multiprocessing's tracker
    executor = grid.RayExecutor(None, threads=1, num_cpus=1)
    try:
        ray.get(ray.remote(lambda: os.getpid()).remote(), timeout=60)  # a worker up: its sockets count too
        context = ray.get_runtime_context()
        session = os.path.join(context.get_temp_dir(), context.get_session_name())
        processes = ({me, *me.children(recursive=True)} - earlier) | naming(session)
        sockets = listening(processes) - before
        names = {name for name, *_ in sockets}
        assert {"gcs_server", "raylet"} <= names, f"Ray's servers not found among {sorted(sockets)}"
        exposed = sorted(s for s in sockets if not is_loopback(s[2]))
        assert exposed == [], f"listening beyond this machine: {exposed}"
    finally:
        executor.close()
    _, alive = psutil.wait_procs(processes - {me}, timeout=15)
    assert alive == [], f"left running after close: {alive}"


def test_a_head_that_would_listen_beyond_loopback_is_refused(monkeypatch):
    """Should Ray bind a server to another address anyway (another version, another platform), the head is shut
    down and bench is told what listened where, and what to use instead."""
    exposed = {("gcs_server", 4242, "0.0.0.0", 6379), ("raylet", 4243, "::ffff:127.0.0.1", 5555)}
    real = grid._listening_sockets
    monkeypatch.setattr(grid, "_listening_sockets", lambda: real() | (exposed if ray.is_initialized() else set()))
    try:
        with pytest.raises(RuntimeError) as caught:
            grid.RayExecutor(None, threads=1, num_cpus=1)
    finally:
        if ray.is_initialized():  # not refused: stop it here, not in the next test
            ray.shutdown()
    message = str(caught.value)
    assert "gcs_server (pid 4242) listens on 0.0.0.0:6379" in message and "raylet" not in message
    assert "--executor local" in message and "--ray-address" in message
    assert not ray.is_initialized()


# -- a two-node cluster on loopback -------------------------------------------------------------------------------


def node_recording_runner(config, observers) -> None:
    """test_bench's fake runner, after writing which Ray node runs the cell (in the folder $MBRL_TEST_NODE_LOG) and
    waiting (at most a minute) until two cells have started: two cells at once, of one CPU each, are on both nodes
    of one CPU each, however fast the first would have finished."""
    node = ray.get_runtime_context().get_node_id()
    log = Path(os.environ[NODE_LOG])
    log.joinpath(f"{config.env}-{config.model.name}").write_text(node)
    deadline = time.time() + 60
    while len(list(log.iterdir())) < 2 and time.time() < deadline:
        time.sleep(0.05)
    fake_runner(config, observers)


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def _stop_cluster(temp_dir: str) -> set[psutil.Process]:
    """Kill every process of the cluster whose Ray folder is `temp_dir`, as `ray stop --force` would (`ray stop`
    itself stops every Ray on the machine); returns those still there after a few rounds."""
    for _ in range(3):  # a raylet may start a worker while the others go
        processes = naming(temp_dir) - {psutil.Process()}
        for process in processes:
            try:
                process.kill()
            except psutil.Error:
                pass
        psutil.wait_procs(processes, timeout=10)
    return naming(temp_dir)


@pytest.fixture
def two_node_cluster():
    """A head and a second node started with `ray start` on this machine, every process on 127.0.0.1, one CPU
    each; yields the address to give --ray-address, the cluster's Ray folder, and the folder where
    node_recording_runner writes.

    Ray replaces 127.0.0.1 and "localhost", as a node's address or as the head's, by this machine's external
    address, except with multi-node clusters switched off (RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0): so the head is
    started with the switch off and --node-ip-address 127.0.0.1. With the switch off, `ray start` refuses to start
    a second node; so that one starts with it on and joins through "LOCALHOST", which the resolver maps to
    127.0.0.1 but Ray does not rewrite, and, without --node-ip-address, takes as its own address the one it reaches
    the head from, 127.0.0.1. It finds the head's folder and session through the head, and registers as a node of
    its own (its own raylet and resources)."""
    temp_dir = tempfile.mkdtemp(prefix="mbrl-ray-")  # short: Ray's Unix sockets live under it
    node_log = Path(temp_dir, "cells")
    node_log.mkdir()
    env = dict(os.environ, RAY_USAGE_STATS_ENABLED="0", **{NODE_LOG: str(node_log)})
    env["PYTHONPATH"] = os.pathsep.join([str(TESTS), env.get("PYTHONPATH", "")])  # workers import this module
    port = _free_port()
    head = [str(RAY), "start", "--head", "--node-ip-address", "127.0.0.1", "--port", str(port), "--num-cpus", "1",
            "--temp-dir", temp_dir, "--include-dashboard", "false"]
    second = [str(RAY), "start", "--address", f"LOCALHOST:{port}", "--num-cpus", "1"]
    # Ray 2.61 asks every node and driver for the cluster's token, and `ray start --head` makes none (a bare
    # ray.init does, in ~/.ray/auth_token): make it there if missing, where the nodes and this driver read it.
    subprocess.run([str(RAY), "get-auth-token", "--generate"], env=env, capture_output=True, timeout=60)
    try:
        for argv, extra in ((head, {"RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0"}), (second, {})):
            started = subprocess.run(argv, env={**env, **extra}, capture_output=True, text=True, timeout=90)
            assert started.returncode == 0, f"{' '.join(argv)} failed:\n{started.stdout}\n{started.stderr}"
        yield f"127.0.0.1:{port}", temp_dir, node_log
    finally:
        left = _stop_cluster(temp_dir)
        shutil.rmtree(temp_dir, ignore_errors=True)
        assert not left, f"cluster processes that would not stop: {left}"


@pytest.mark.timeout(120)
def test_bench_runs_cells_on_both_nodes_of_a_cluster_and_stores_every_episode(two_node_cluster, tmp_path):
    address, temp_dir, node_log = two_node_cluster
    db = tmp_path / "r.db"
    argv = bench_args(db, "--executor", "ray", "--ray-address", address, "--threads", "1",
                      "--cell-runner", "test_ray:node_recording_runner")
    assert cli_main(argv) == 0

    executor = grid.RayExecutor(address)  # the cluster stays up after bench: ask it for its nodes
    try:
        nodes = {node["NodeID"] for node in ray.nodes() if node["Alive"]}
        ips = {node["NodeManagerAddress"] for node in ray.nodes() if node["Alive"]}
    finally:
        executor.close()
    assert len(nodes) == 2 and ips == {"127.0.0.1"}
    sockets = listening(naming(temp_dir))
    assert {"gcs_server", "raylet"} <= {name for name, *_ in sockets}
    assert [s for s in sockets if not is_loopback(s[2])] == [], "the cluster listens beyond this machine"
    ran_on = {path.name: path.read_text() for path in node_log.iterdir()}
    cells = [f"{env}-{model}" for env in ("pendulum", "reacher") for model in ("det_nn", "oracle")]
    assert sorted(ran_on) == sorted(cells)
    assert set(ran_on.values()) == nodes, f"the cells ran on {ran_on}, the nodes are {nodes}"

    # every episode of every seed came back to the driver, the one writer
    expected = [(env, model, seed, episode, fake_return(env, model, seed, episode))
                for env in ("pendulum", "reacher") for model in ("det_nn", "oracle")
                for seed in (0, 1) for episode in range(3)]
    assert episodes_of(db) == sorted(expected)
    assert [status for _, _, _, status, _ in runs_of(db)] == ["done"] * 4
