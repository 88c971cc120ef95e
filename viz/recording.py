"""Rerun recordings of a run: what the planner believed would happen (planned trajectories) against what did.

`RerunRecorder` is an observer of the loop (`mbrl_mujoco.events`). It buffers one seed's control steps and writes
each chosen episode at its end with `send_columns` (one call per entity per episode, not per step), to an `.rrd`
file through a recording stream of its own, so several recordings in one process do not mix. Open the file with
`rerun PATH.rrd`; viz/README.md describes the layout.

Timelines: `step` (control step within the episode), `global_step` (control steps since the run started) and
`episode` (from 0, the random episode, as the store, the tables and the plots count). Entities, for the recorded seed (`<name>` is an observation dimension's
name):

| entity | what | when |
| --- | --- | --- |
| `obs/<name>/executed` | the observation before the step | every step |
| `obs/<name>/planned` | the previous step's plan's prediction of this observation (one step ahead) | steps after a planned one |
| `obs/<name>/band` | that prediction ± 2 epistemic standard deviations (two series) | where the model has epistemic variance |
| `plan/<name>/chosen` | 2D line: the current observation, then the chosen plan's H predictions; x is the lead time | planned steps |
| `plan/<name>/band`, `/candidates`, `/executed` | ± 2σ lines; the K candidate sequences' predictions; what then actually happened over the same H steps | planned steps |
| `reward`, `explored`, `action/<actuator>` | r(s, a), 1 where the action came from exploration, the action | every step |
| `planned_return/chosen`, `/candidates` | the predicted return of the chosen and the candidate sequences | planned steps |
| `world/bodies/<body>` | the body's pose after the step (its geoms are static children) | every step |
| `world/plan`, `world/candidates` | the task point (pole tip, fingertip, torso) along the predicted states, through the task's kinematics | planned steps |
| `world/executed` | the same point along the executed states over the plan's H steps | every step |
| `world/trail` | the point's whole executed path in the episode | once per episode, at its first step |

The robot is drawn after the step's action, so the plan's first predicted point and the drawn pose are the same
instant; the observation series show the state before the step, as the planner saw it.
"""

from __future__ import annotations

import os
import shutil
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from mbrl_mujoco.events import BaseObserver, EpisodeEvent, StepEvent
from mbrl_mujoco.tasks import Task
from mbrl_mujoco.viz.geometry import body_entity, geom_archetypes, task_view
from mbrl_mujoco.viz.record_options import EpisodeSelection, check_record_path

__all__ = ["EpisodeSelection", "RerunRecorder", "check_record_path"]

APPLICATION_ID = "mbrl_mujoco"
BAND_SIGMAS = 2.0
"""Half-width of the epistemic band, in standard deviations of the model's epistemic variance."""

_EXECUTED, _PLANNED, _BAND = (90, 170, 255), (255, 140, 30), (255, 200, 150)
_RUNNER, _TRAIL = (150, 150, 160), (110, 200, 110)
_LINE = rr.components.Radius.ui_points(1.5)
_THIN_LINE = rr.components.Radius.ui_points(0.75)


# ---------------------------------------------------------------------------------------------------------------
# The recorder


def _lines(x: np.ndarray, start: np.ndarray, values: np.ndarray) -> np.ndarray:
    """2D lines from `start (P,)` through `values (P × … × H)`: `(P × … × (H+1) × 2)`, x coordinates `x (H+1,)`."""
    first = np.broadcast_to(start.reshape((-1,) + (1,) * (values.ndim - 1)), values.shape[:-1] + (1,))
    y = np.concatenate([first, values], axis=-1)
    return np.stack([np.broadcast_to(x, y.shape), y], axis=-1)


@dataclass(frozen=True)
class _Row:
    """One control step of the recorded seed (shapes without the seed axis)."""

    episode: int
    step: int
    global_step: int
    obs: np.ndarray
    action: np.ndarray
    reward: float
    next_obs: np.ndarray
    explored: bool
    physics: np.ndarray
    predicted: np.ndarray | None  # H × obs_dim
    epistemic: np.ndarray | None  # H × obs_dim (variance)
    planned_return: float
    candidate_predicted: np.ndarray | None  # K × H × obs_dim
    candidate_returns: np.ndarray | None  # K


RRD_FOOTER = b"RRF2FOOT"
"""What a finished rerun recording ends with (before a 4-byte version): rerun's file sink writes it when the
stream closes, and cannot when the disk filled up (it only logs that, and the run would go on to exit 0)."""


class RecordingIncomplete(OSError):
    """The recording file was not written to its end (a full disk, most likely)."""


def check_complete(path: Path) -> None:
    """Raise RecordingIncomplete unless the closed recording at `path` ends with rerun's footer."""
    with open(path, "rb") as f:
        f.seek(max(0, path.stat().st_size - len(RRD_FOOTER) - 4))
        tail = f.read()
    if not tail.startswith(RRD_FOOTER):
        free = shutil.disk_usage(path.parent).free
        raise RecordingIncomplete(f"the recording {path} is incomplete: rerun could not write it to its end "
                                  f"({free} bytes free on its disk); the results store is not affected")


class RerunRecorder(BaseObserver):
    """Writes one seed's chosen episodes to a rerun recording (see the module docstring for what it holds).

    `episodes`: an `EpisodeSelection` or its text ('last', 'all', '1,5,10'). `seed`: which of the run's seeds to
    record (a seed value, default the first). `candidates`: how many candidate sequences to draw (at most what the
    planner reports). The file is created when the run starts and complete once the run ends (`on_run_end`).
    """

    wants_steps = True

    def __init__(
        self,
        path: str | os.PathLike,
        task: Task,
        *,
        episodes: str | EpisodeSelection = "last",
        seed: int | None = None,
        candidates: int = 3,
        application_id: str = APPLICATION_ID,
    ):
        if candidates < 0:
            raise ValueError(f"candidates must be at least 0, got {candidates}")
        self.path = check_record_path(path)
        self.task = task
        self.selection = EpisodeSelection.parse(episodes)
        self.seed = seed
        self.candidates = int(candidates)
        self.application_id = application_id
        self.kinematics, self._qpos_from_obs = task_view(task)
        self.recorded_episodes: list[int] = []
        self._rec: rr.RecordingStream | None = None
        self._seed_index = 0
        self._global_step = 0
        self._rows: list[_Row] = []
        self._pending: list[_Row] = []  # with 'last': the latest finished episode, written when the run ends

    # ------------------------------------------------------------ observer protocol

    def on_run_start(self, config: dict[str, Any], seeds: list[int]) -> None:
        seeds = list(seeds)
        seed = seeds[0] if self.seed is None else self.seed
        if seed not in seeds:
            raise ValueError(f"--record-seed {seed} is not one of the run's seeds {seeds}")
        self._seed_index = seeds.index(seed)
        self.seed = seed
        rec = rr.RecordingStream(application_id=self.application_id, recording_id=uuid.uuid4(), send_properties=False)
        rec.save(self.path, default_blueprint=self.blueprint())
        rec.send_recording_name(f"{self.task.name} seed {seed}")
        self._rec = rec
        self._log_static(config, seed)

    def on_step(self, event: StepEvent) -> None:
        episode = event.episode
        wanted = self.selection.mode != "list" or episode in self.selection.episodes
        if wanted:
            self._rows.append(self._row(event, self._global_step))
        self._global_step += 1

    def on_episode(self, event: EpisodeEvent) -> None:
        rows, self._rows = self._rows, []
        if not rows:
            return
        if self.selection.mode == "last":
            self._pending = rows
        else:
            self._write_episode(rows)

    def on_run_end(self, error: BaseException | None) -> None:
        if self._rec is None:
            return
        # After a failure the episode in flight is the most telling one; it is written as far as it got.
        rows = self._rows or self._pending
        self._rows, self._pending = [], []
        try:
            if rows:
                self._write_episode(rows)
        finally:
            self._rec.disconnect()  # flushes and closes the file
            self._rec = None
        check_complete(self.path)

    # ------------------------------------------------------------ buffering

    def _row(self, event: StepEvent, global_step: int) -> _Row:
        s = self._seed_index
        plan = event.plan
        predicted = epistemic = candidate_predicted = candidate_returns = None
        planned_return = float("nan")
        if plan is not None:
            k = min(self.candidates, plan.candidate_predicted.shape[1])
            predicted = np.array(plan.predicted[s], dtype=np.float64)
            epistemic = None if plan.epistemic is None else np.array(plan.epistemic[s], dtype=np.float64)
            planned_return = float(plan.planned_return[s])
            candidate_predicted = np.array(plan.candidate_predicted[s, :k], dtype=np.float64)
            candidate_returns = np.array(plan.candidate_returns[s, :k], dtype=np.float64)
        return _Row(
            episode=int(event.episode),
            step=int(event.step),
            global_step=global_step,
            obs=np.array(event.obs[s], dtype=np.float64),
            action=np.array(event.action[s], dtype=np.float64),
            reward=float(event.reward[s]),
            next_obs=np.array(event.next_obs[s], dtype=np.float64),
            explored=bool(event.explored[s]),
            physics=np.array(event.physics[s], dtype=np.float64),
            predicted=predicted,
            epistemic=epistemic,
            planned_return=planned_return,
            candidate_predicted=candidate_predicted,
            candidate_returns=candidate_returns,
        )

    # ------------------------------------------------------------ writing

    def _send(self, entity: str, times: list[rr.TimeColumn], columns: Any) -> None:
        rr.send_columns(entity, indexes=times, columns=columns, recording=self._rec)

    @staticmethod
    def _times(rows: list[_Row]) -> list[rr.TimeColumn]:
        return [
            rr.TimeColumn("step", sequence=[r.step for r in rows]),
            rr.TimeColumn("global_step", sequence=[r.global_step for r in rows]),
            rr.TimeColumn("episode", sequence=[r.episode for r in rows]),
        ]

    def _write_episode(self, rows: list[_Row]) -> None:
        task, kin = self.task, self.kinematics
        names = task.obs_names
        n_steps, horizon_all = len(rows), self._times(rows)
        obs = np.stack([r.obs for r in rows])  # T × D
        # Executed observations s_0 … s_T: each step's obs and, last, the final step's next_obs.
        visited = np.concatenate([obs, rows[-1].next_obs[None]], axis=0)
        xpos, xquat, qpos, point = kin.from_states(np.stack([r.physics for r in rows]))

        # -- every step: executed observations, reward, actions, body poses, the point's executed path
        for d, name in enumerate(names):
            self._send(f"obs/{name}/executed", horizon_all, rr.Scalars.columns(scalars=obs[:, d]))
        self._send("reward", horizon_all, rr.Scalars.columns(scalars=[r.reward for r in rows]))
        self._send("explored", horizon_all, rr.Scalars.columns(scalars=[float(r.explored) for r in rows]))
        actions = np.stack([r.action for r in rows])
        for a, name in enumerate(self._actuator_names()):
            self._send(f"action/{name}", horizon_all, rr.Scalars.columns(scalars=actions[:, a]))
        for body in range(1, kin.model.nbody):  # the world body does not move
            self._send(
                body_entity(kin.model, body),
                horizon_all,
                rr.Transform3D.columns(translation=xpos[:, body], quaternion=xquat[:, body]),
            )
        plan_rows = [i for i, r in enumerate(rows) if r.predicted is not None]
        horizon = rows[plan_rows[0]].predicted.shape[0] if plan_rows else 1
        self._send(
            "world/executed",
            horizon_all,
            rr.LineStrips3D.columns(strips=[point[i : i + horizon] for i in range(n_steps)]),
        )
        self._send("world/trail", self._times(rows[:1]), rr.LineStrips3D.columns(strips=[point]))

        if plan_rows:
            self._write_plans(rows, plan_rows, visited, qpos, horizon)
        self.recorded_episodes.append(rows[0].episode)

    def _write_plans(
        self, rows: list[_Row], plan_rows: list[int], visited: np.ndarray, qpos: np.ndarray, horizon: int
    ) -> None:
        task, kin = self.task, self.kinematics
        planned = [rows[i] for i in plan_rows]
        times = self._times(planned)
        n_plans = len(planned)
        predicted = np.stack([r.predicted for r in planned])  # P × H × D
        has_band = all(r.epistemic is not None for r in planned)
        k = min(r.candidate_predicted.shape[0] for r in planned)
        shown = np.stack([r.candidate_predicted[:k] for r in planned])  # P × K × H × D

        # -- returns
        self._send("planned_return/chosen", times, rr.Scalars.columns(scalars=[r.planned_return for r in planned]))
        if k:
            returns = np.stack([r.candidate_returns[:k] for r in planned])
            self._send("planned_return/candidates", times, rr.Scalars.columns(scalars=returns.ravel()).partition([k] * n_plans))

        # -- 3D: the task point along the predicted states
        anchors = qpos[plan_rows]
        plan_points = kin.points_from_qpos(self._qpos_from_obs(predicted, anchors, task.dt))
        self._send("world/plan", times, rr.LineStrips3D.columns(strips=list(plan_points)))
        if k:
            candidate_q = self._qpos_from_obs(shown, np.repeat(anchors[:, None], k, axis=1), task.dt)
            candidate_points = kin.points_from_qpos(candidate_q).reshape(n_plans * k, horizon, 3)
            self._send("world/candidates", times, rr.LineStrips3D.columns(strips=list(candidate_points)).partition([k] * n_plans))

        # -- one step ahead, aligned with the observation it predicts (the next row)
        ahead = [j for j, i in enumerate(plan_rows) if i + 1 < len(rows)]
        ahead_times = self._times([rows[plan_rows[j] + 1] for j in ahead])
        if has_band:
            sigma = BAND_SIGMAS * np.sqrt(np.maximum(np.stack([r.epistemic for r in planned]), 0.0))  # P × H × D

        # -- 2D: per dimension, lead time 0 … H on x (scaled to the dimension's range so the view is not a sliver)
        lead = np.arange(horizon + 1, dtype=np.float64)
        windows = [visited[i : i + horizon + 1] for i in plan_rows]  # what actually followed
        for d, name in enumerate(task.obs_names):
            if ahead:
                self._send(f"obs/{name}/planned", ahead_times, rr.Scalars.columns(scalars=predicted[ahead, 0, d]))
                if has_band:
                    band = np.stack([predicted[ahead, 0, d] - sigma[ahead, 0, d], predicted[ahead, 0, d] + sigma[ahead, 0, d]], -1)
                    self._send(f"obs/{name}/band", ahead_times, rr.Scalars.columns(scalars=band.ravel()).partition([2] * len(ahead)))
            span = float(np.ptp(visited[:, d]))
            x = lead * ((span if span > 1e-9 else 1.0) / horizon)
            start = visited[plan_rows, d]  # P

            self._send(f"plan/{name}/chosen", times, rr.LineStrips2D.columns(strips=list(_lines(x, start, predicted[:, :, d]))))
            self._send(
                f"plan/{name}/executed",
                times,
                rr.LineStrips2D.columns(strips=[np.stack([x[: len(w)], w[:, d]], -1) for w in windows]),
            )
            if has_band:
                bounds = np.stack([predicted[:, :, d] - sigma[:, :, d], predicted[:, :, d] + sigma[:, :, d]], 1)  # P × 2 × H
                self._send(f"plan/{name}/band", times, rr.LineStrips2D.columns(strips=list(_lines(x, start, bounds).reshape(-1, horizon + 1, 2))).partition([2] * n_plans))
            if k:
                lines = _lines(x, start, shown[:, :, :, d]).reshape(-1, horizon + 1, 2)
                self._send(f"plan/{name}/candidates", times, rr.LineStrips2D.columns(strips=list(lines)).partition([k] * n_plans))

    # ------------------------------------------------------------ static content and layout

    def _actuator_names(self) -> list[str]:
        model = self.kinematics.model
        return [model.actuator(a).name or f"actuator{a}" for a in range(model.nu)]

    def _log_static(self, config: dict[str, Any], seed: int) -> None:
        rec = self._rec
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        # Styles only: a static `strips` component would hide the per-step strips (static data wins in the viewer).
        for path, archetypes in geom_archetypes(self.kinematics.model):
            for archetype in archetypes:
                rec.log(path, archetype, static=True)
        rec.log("world/plan", rr.LineStrips3D.from_fields(colors=[_PLANNED], radii=[_LINE]), static=True)
        rec.log("world/candidates", rr.LineStrips3D.from_fields(colors=[_RUNNER], radii=[_THIN_LINE]), static=True)
        rec.log("world/executed", rr.LineStrips3D.from_fields(colors=[_EXECUTED], radii=[_LINE]), static=True)
        rec.log("world/trail", rr.LineStrips3D.from_fields(colors=[_TRAIL], radii=[_THIN_LINE]), static=True)
        for name in self.task.obs_names:
            rec.log(f"obs/{name}/executed", rr.SeriesLines(colors=[_EXECUTED], names=["executed"]), static=True)
            rec.log(f"obs/{name}/planned", rr.SeriesLines(colors=[_PLANNED], names=["planned, 1 step ahead"]), static=True)
            rec.log(
                f"obs/{name}/band",
                rr.SeriesLines(colors=[_BAND, _BAND], names=[f"−{BAND_SIGMAS:g}σ", f"+{BAND_SIGMAS:g}σ"], widths=[0.5, 0.5]),
                static=True,
            )
            for part in ("chosen", "executed", "band", "candidates"):  # 2D views draw y downward; flip it up
                rec.log(f"plan/{name}/{part}", rr.Transform3D(scale=[1.0, -1.0, 1.0]), static=True)
            rec.log(f"plan/{name}/chosen", rr.LineStrips2D.from_fields(colors=[_PLANNED], radii=[_LINE]), static=True)
            rec.log(f"plan/{name}/executed", rr.LineStrips2D.from_fields(colors=[_EXECUTED], radii=[_LINE]), static=True)
            rec.log(f"plan/{name}/band", rr.LineStrips2D.from_fields(colors=[_BAND], radii=[_THIN_LINE]), static=True)
            rec.log(f"plan/{name}/candidates", rr.LineStrips2D.from_fields(colors=[_RUNNER], radii=[_THIN_LINE]), static=True)
        rec.log("reward", rr.SeriesLines(colors=[_EXECUTED], names=["reward r(s, a)"]), static=True)
        rec.log("explored", rr.SeriesLines(colors=[_RUNNER], names=["explored"]), static=True)
        rec.log("planned_return/chosen", rr.SeriesLines(colors=[_PLANNED], names=["chosen"]), static=True)
        rec.log(
            "planned_return/candidates",
            rr.SeriesLines(colors=[_RUNNER] * self.candidates, names=[f"candidate {i + 1}" for i in range(self.candidates)]),
            static=True,
        )
        rec.log("about", rr.TextDocument(self._about(config, seed), media_type=rr.MediaType.MARKDOWN), static=True)

    def _about(self, config: dict[str, Any], seed: int) -> str:
        point = self.kinematics.point.label
        model = config.get("model", {})
        model_name = model.get("name", model) if isinstance(model, dict) else model
        return (
            f"# {self.task.name}, seed {seed}\n\n"
            f"Model: `{model_name or 'unknown'}`. Episodes recorded: `{self.selection}`.\n\n"
            f"- **3D**: the robot after each step's action; orange: the task point (`{point}`) along the chosen plan's "
            "predicted states; blue: the same point along what was then executed; grey: candidate plans; "
            "green: the episode's whole path.\n"
            "- **executed vs planned**: each observation dimension over time, with the previous step's one-step-ahead "
            f"prediction and its ±{BAND_SIGMAS:g}σ epistemic band where the model has one.\n"
            "- **plan over the horizon**: at the current step, the chosen plan's predictions (orange) against what "
            "actually followed (blue) for H steps; x is the lead time, stretched to the dimension's range.\n"
        )

    def blueprint(self) -> rrb.Blueprint:
        """The layout the recording opens with: the robot, reward and returns; per-dimension plots in tabs."""
        names = self.task.obs_names
        return rrb.Blueprint(
            rrb.Horizontal(
                rrb.Vertical(
                    rrb.Spatial3DView(name="robot", origin="world"),
                    rrb.TimeSeriesView(name="reward", origin="reward"),
                    rrb.TimeSeriesView(name="planned return", origin="planned_return"),
                    row_shares=[3, 1, 1],
                ),
                rrb.Tabs(
                    rrb.Grid(*[rrb.TimeSeriesView(name=n, origin=f"obs/{n}") for n in names], name="executed vs planned"),
                    rrb.Grid(*[rrb.Spatial2DView(name=n, origin=f"plan/{n}") for n in names], name="plan over the horizon"),
                    rrb.Grid(
                        rrb.TimeSeriesView(name="action", origin="action"),
                        rrb.TimeSeriesView(name="explored", origin="explored"),
                        name="actions",
                    ),
                    rrb.TextDocumentView(name="about", origin="about"),
                ),
                column_shares=[2, 3],
            ),
            rrb.BlueprintPanel(state="collapsed"),
            rrb.SelectionPanel(state="collapsed"),
            rrb.TimePanel(state="expanded", timeline="global_step"),
        )
