"""Shared test settings."""

import os

import pytest
import torch


def pytest_xdist_auto_num_workers(config):
    """`-n auto`'s count: one test process for each core this process may run on, at most 8 (the suite's longest
    tests set its time beyond that, and each process imports torch); PYTEST_XDIST_AUTO_NUM_WORKERS overrides it.
    xdist's own count takes psutil's physical cores, one on a machine of two hyperthreads."""
    if "PYTEST_XDIST_AUTO_NUM_WORKERS" in os.environ:
        return None  # xdist reads it
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1  # not on macOS
    return min(cores, 8)


@pytest.fixture(autouse=True, scope="session")
def one_thread():
    """One torch thread for the whole suite: the test tensors are tiny, and on a shared 2-core machine a second
    intra-op thread only contends (20× slower here). It also sizes MujocoSim's rollout pool."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture
def restore_threads(monkeypatch):
    """For a test whose command sets the thread settings of this process (`grid.set_threads`: `--threads`, a bench
    or rerun with `--workers 0`): torch's threads and the thread variables as they were, after it."""
    before = torch.get_num_threads()
    for name in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        if name in os.environ:
            monkeypatch.setenv(name, os.environ[name])
        else:
            monkeypatch.delenv(name, raising=False)
    yield
    torch.set_num_threads(before)


@pytest.fixture
def second_fit_diverges(monkeypatch):
    """Make every model the loop builds raise ModelDiverged on its second fit (the first, after the random
    episode, succeeds). Yields the message the error carries."""
    import mbrl_mujoco.loop as loop
    from mbrl_mujoco.models.base import ModelDiverged

    message = "loss became NaN in epoch 3"
    real_build = loop.build_model

    def build(config, task, generators):
        model = real_build(config, task, generators)
        fits = []

        def fit(inputs, targets):
            fits.append(1)
            if len(fits) == 2:
                raise ModelDiverged(message)
            return type(model).fit(model, inputs, targets)

        model.fit = fit
        return model

    monkeypatch.setattr(loop, "build_model", build)
    return message


@pytest.fixture
def installed_entry_points(monkeypatch):
    """`install(group, {name: "module:Class"})` makes those the installed entry points of `group`, as a package's
    pyproject.toml would (the other groups stay as installed); the process's read of them is redone before and
    after the test."""
    import importlib.metadata

    from mbrl_mujoco import plugins

    real = importlib.metadata.entry_points
    fake: dict[str, importlib.metadata.EntryPoints] = {}

    def entry_points(**params):
        group = params.get("group")
        return fake[group] if group in fake else real(**params)

    def install(group: str, targets: dict[str, str]) -> None:
        fake[group] = importlib.metadata.EntryPoints(
            importlib.metadata.EntryPoint(name, value, group) for name, value in targets.items())
        plugins.entry_points.cache_clear()

    monkeypatch.setattr(importlib.metadata, "entry_points", entry_points)
    yield install
    monkeypatch.undo()
    plugins.entry_points.cache_clear()
