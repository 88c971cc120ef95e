"""Our random-shooting control step beside mbrl-lib 0.2.0's `ModelEnv.evaluate_action_sequences`, same sizes, one run.

    python -m benchmarks.vs_mbrllib [--peer-python PATH] [--repeats 5] [--rounds 15] [--threads 2]
                                    [--envs pendulum half_cheetah] [--models det_nn det_ensemble]

Both sides plan N = 500 sequences × H = 20 steps for S = 1 seed on `--threads` torch threads (the same torch build
on both sides where the peer was installed as below), with Table 4's networks: pendulum 2×32 (obs 3, act 1),
half_cheetah 3×250 (obs 17, act 6); det_nn and the 5-member deterministic ensemble. N, H and the widths are read
from the paper profile (`resolve_config`) and sent to the peer, so the two sides cannot drift apart.

- **Ours**: one call of the paper profile's planner (`planner_class`, random shooting) on a model fitted for one
  epoch on a full random buffer (benchmarks.planning's `fitted_cell`), `uncertainty=False` as the loop's step:
  sampling the S × N × H actions, `imagine` (H predictions of the member mean), the task's own reward, top-k
  (the plan and its 3 runners-up) and the copy of the plan to the host.
- **Theirs**: one `evaluate_action_sequences(actions, state, num_particles=1)` on fixed action sequences, in mbrl-lib's
  own interpreter (benchmarks/_mbrllib_peer.py, whose docstring describes the model): tiling the state, H model
  steps (the member mean under "expectation" propagation, plus, for the ensemble, the log-variance head and a
  Gaussian draw that mbrl-lib 0.2.0 cannot switch off there), the reward of the shared peer script (one coordinate
  less 0.1·|a|²) and the termination bookkeeping. Sampling the sequences and choosing the best are its optimizer's
  work, not timed: ours does that much more.

The two alternate config by config within each round, the first side swapped every round, while the other side
waits idle. Each round reports per side the median of `--repeats` calls (after one warm-up), wall and process CPU
time (the other process on a shared machine disturbs CPU time much less); the table gives the median over rounds
of those medians and of the per-round ratios theirs / ours, and the range of the per-round CPU ratios (a round of
the four configurations takes about 3 s on one thread; the whole run about a minute). Targets (issue 18): ratio
≥ 3 on the pendulum networks, ≥ 1.5 on half_cheetah's; `met` is judged on both ratios.

The peer interpreter (`--peer-python`, else $MBRL_LIB_PYTHON, else ~/.venv-mbrllib/bin/python) is never a
dependency of the project; without it the script says how to install it and exits with status 2.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import torch

from benchmarks._common import Timing, matmul_gflops, print_table, timing
from benchmarks.planning import fitted_cell
from mbrl_mujoco.models.mlp import layer_sizes

ROOT = Path(__file__).resolve().parents[1]
PEER_VARIABLE = "MBRL_LIB_PYTHON"
DEFAULT_PEER = Path.home() / ".venv-mbrllib" / "bin" / "python"
INSTALL = """\
mbrl-lib 0.2.0 needs a virtual environment of its own (it pins packages that break on the project's Python):

    PEER="$HOME/.venv-mbrllib"   # any folder outside the project
    python3 -m venv "$PEER"
    "$PEER"/bin/pip install torch==2.13.0 numpy "omegaconf>=2.3" "hydra-core==1.3.8" termcolor tqdm matplotlib "gymnasium==0.26.3"
    "$PEER"/bin/pip install --no-deps mbrl==0.2.0

then pass --peer-python "$PEER"/bin/python (or set $MBRL_LIB_PYTHON)."""

ENVS = ("pendulum", "half_cheetah")
MODELS = ("det_nn", "det_ensemble")
TARGETS = {"pendulum": 3.0, "half_cheetah": 1.5}
"""Issue 18's targets for theirs / ours, per task."""


class PeerUnavailable(RuntimeError):
    pass


class Peer:
    """mbrl-lib's side: a benchmarks._mbrllib_peer process in the peer interpreter, asked for one timing at a time."""

    def __init__(self, python: Path, *, threads: int, n: int, horizon: int, configs: list[dict]):
        self.process = subprocess.Popen(
            [str(python), "-m", "benchmarks._mbrllib_peer", "--threads", str(threads)],
            cwd=ROOT, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
        )
        self.info = self._ask({"n": n, "horizon": horizon, "configs": configs})
        if not self.info.get("ready"):
            raise PeerUnavailable(f"the peer answered {self.info}")

    def _ask(self, request: dict) -> dict:
        try:
            self.process.stdin.write(json.dumps(request) + "\n")
            self.process.stdin.flush()
        except BrokenPipeError:
            pass
        line = self.process.stdout.readline()
        if not line:
            self.process.wait()
            raise PeerUnavailable(f"the peer process ended (status {self.process.returncode}); its error is above")
        return json.loads(line)

    def time(self, key: str, repeats: int) -> Timing:
        answer = self._ask({"key": key, "repeats": repeats})
        return Timing(answer["wall"], answer["cpu"])

    def close(self) -> None:
        self.process.stdin.close()
        self.process.wait(timeout=60)


def peer_python(arg: str | None) -> Path:
    return Path(arg or os.environ.get(PEER_VARIABLE) or DEFAULT_PEER).expanduser()


def check_layers(key: str, ours: list[tuple[int, int]], theirs: list[list[int]], members: int) -> None:
    """Theirs must be our network, but for the ensemble's log-variance head (twice the outputs)."""
    *hidden, (fan_in, out) = ours
    expected = [list(s) for s in hidden] + [[fan_in, out * (1 if members == 1 else 2)]]
    if theirs != expected:
        raise RuntimeError(f"{key}: mbrl-lib built layers {theirs}, expected {expected} (ours {ours})")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--peer-python", help=f"mbrl-lib's interpreter (default ${PEER_VARIABLE}, else {DEFAULT_PEER})")
    parser.add_argument("--repeats", type=int, default=5, help="calls per side, config and round (median; ≥ 5)")
    parser.add_argument("--rounds", type=int, default=15, help="alternating rounds (median over them)")
    parser.add_argument("--threads", type=int, default=2, help="torch threads, both sides")
    parser.add_argument("--envs", nargs="+", default=list(ENVS), choices=ENVS)
    parser.add_argument("--models", nargs="+", default=list(MODELS), choices=MODELS)
    args = parser.parse_args()
    if args.repeats < 5 or args.rounds < 1:
        parser.error("need --repeats ≥ 5 and --rounds ≥ 1")
    python = peer_python(args.peer_python)
    if not python.exists():
        print(f"mbrl-lib's interpreter {python} not found.\n\n{INSTALL}", file=sys.stderr)
        sys.exit(2)

    start = time.perf_counter()
    torch.set_num_threads(args.threads)
    gflops = matmul_gflops()
    cells, configs = {}, []
    for env in args.envs:
        for model in args.models:
            key = f"{env}/{model}"
            cell = cells[key] = fitted_cell(env, model, 1, device="cpu")
            cell.sim.close()
            configs.append({
                "key": key, "obs_dim": cell.task.obs_dim, "act_dim": cell.task.act_dim,
                "hidden": list(cell.config.model.hidden), "members": cell.config.model.members,
                "obs": cell.obs[0].tolist(),
            })
            print(f"  built {key} ({'×'.join(map(str, cell.config.model.hidden))}, "
                  f"E={cell.config.model.members})", flush=True)
    planner = next(iter(cells.values())).config.planner
    try:
        peer = Peer(python, threads=args.threads, n=planner.n_sequences, horizon=planner.horizon, configs=configs)
    except (OSError, PeerUnavailable) as err:
        print(f"mbrl-lib's interpreter {python} could not run the peer: {err}\n\n{INSTALL}", file=sys.stderr)
        sys.exit(2)
    for c in configs:
        task = cells[c["key"]].task
        ours = layer_sizes(task.obs_dim + task.act_dim, c["hidden"], task.obs_dim)
        check_layers(c["key"], ours, peer.info["layers"][c["key"]], c["members"])

    def ours(key: str) -> Timing:
        cell = cells[key]
        with torch.no_grad():
            return timing(lambda: cell.planner(cell.obs, uncertainty=False), repeats=args.repeats)

    rounds: dict[str, list[tuple[Timing, Timing]]] = {key: [] for key in cells}
    for r in range(args.rounds):
        for key in cells:
            if r % 2 == 0:
                theirs_t = peer.time(key, args.repeats)
                ours_t = ours(key)
            else:
                ours_t = ours(key)
                theirs_t = peer.time(key, args.repeats)
            rounds[key].append((ours_t, theirs_t))
            print(f"  round {r + 1}/{args.rounds} {key}: ours {1e3 * ours_t.wall:.1f} ms "
                  f"(cpu {1e3 * ours_t.cpu:.1f}), mbrl-lib {1e3 * theirs_t.wall:.1f} ms (cpu {1e3 * theirs_t.cpu:.1f}): "
                  f"{theirs_t.wall / ours_t.wall:.2f}x (cpu {theirs_t.cpu / ours_t.cpu:.2f}x)", flush=True)
    peer.close()

    rows = []
    for key, pairs in rounds.items():
        env, model = key.split("/")
        config = cells[key].config.model

        def med(values) -> float:
            return statistics.median(values)

        wall_ratio = med(t.wall / o.wall for o, t in pairs)
        cpu_ratio = med(t.cpu / o.cpu for o, t in pairs)
        target = TARGETS[env]
        met = {(True, True): "yes", (False, False): "no", (True, False): "wall only", (False, True): "cpu only"}[
            wall_ratio >= target, cpu_ratio >= target]
        rows.append([
            env, model, f"{len(config.hidden)}×{config.hidden[0]}, E={config.members}",
            f"{1e3 * med(o.wall for o, _ in pairs):.1f}", f"{1e3 * med(o.cpu for o, _ in pairs):.1f}",
            f"{1e3 * med(t.wall for _, t in pairs):.1f}", f"{1e3 * med(t.cpu for _, t in pairs):.1f}",
            f"{wall_ratio:.2f}x", f"{cpu_ratio:.2f}x",
            f"{min(t.cpu / o.cpu for o, t in pairs):.2f}–{max(t.cpu / o.cpu for o, t in pairs):.2f}",
            f"≥ {target:g}x", met,
        ])
    print()
    print_table(
        ["env", "model", "network", "ours ms", "ours cpu ms", "mbrl-lib ms", "mbrl-lib cpu ms", "theirs/ours",
         "theirs/ours (cpu)", "rounds' range (cpu)", "target", "met"],
        rows,
        title=(
            f"random-shooting step (ours) against mbrl-lib {peer.info['mbrl']} evaluate_action_sequences (theirs): "
            f"N={planner.n_sequences}, H={planner.horizon}, S=1, cpu, torch threads {args.threads} "
            f"(torch {torch.__version__} ours, {peer.info['torch']} theirs); medians over {args.rounds} rounds of "
            f"medians of {args.repeats}; dense matmul {gflops:.0f} GFLOP/s"
        ),
    )
    print(f"\ntook {time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    main()
