"""The results store: schema and version, what a run row records, one transaction per episode, read-only access."""

from __future__ import annotations

import json
import sqlite3

import numpy as np
import torch
import pytest

from mbrl_mujoco.config import config_hash, config_to_dict
from mbrl_mujoco.profiles import resolve_config
from mbrl_mujoco.events import EpisodeEvent
from mbrl_mujoco.results import APPLICATION_ID, SCHEMA_VERSION, ResultsStore, StoreError, StoreWriter, hash_config, _seal
from mbrl_mujoco.statistics import pooled_mean_se, seed_statistics

SEEDS = [3, 7]


@pytest.fixture(scope="module")
def config():
    return resolve_config("pendulum", "det_ensemble", profile="quick", seeds=SEEDS, device="cpu",
                          overrides={"episodes": "2"})


def event(episode, returns=(1.0, 2.0), **diagnostics):
    return EpisodeEvent(episode, np.array(returns, float), {k: np.array(v, float) for k, v in diagnostics.items()},
                        {"planning": 0.5, "training": 0.25, "simulation": 0.125, "wall": 1.0})


def test_a_new_store_carries_its_schema_version(tmp_path):
    path = tmp_path / "r.db"
    ResultsStore(path).close()
    with sqlite3.connect(path) as conn:
        assert conn.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION
        assert conn.execute("PRAGMA application_id").fetchone()[0] == APPLICATION_ID
        assert conn.execute("PRAGMA journal_mode").fetchone()[0] == "delete"  # self-contained once closed
    conn.close()
    ResultsStore(path).close()  # reopening our own store is fine


def test_a_store_closed_while_another_process_holds_it_leaves_its_runs_in_the_file(tmp_path, config):
    # Two benches share a store. The one that finishes cannot turn the journal back (the other holds the file), but
    # what it wrote must be in the file itself, where a copy or a commit of the file alone finds it.
    path = tmp_path / "r.db"
    other = ResultsStore(path)
    StoreWriter(other, config_to_dict(config), config.seeds).on_run_start(config_to_dict(config), list(config.seeds))
    with ResultsStore(path) as store:
        writer = StoreWriter(store, config_to_dict(config), config.seeds)
        writer.on_run_start(config_to_dict(config), list(config.seeds))
        writer.on_episode(event(0))
        writer.on_run_end(None)
    copy = tmp_path / "copy.db"
    copy.write_bytes(path.read_bytes())  # the file alone, without the log beside it
    with sqlite3.connect(copy) as conn:
        assert conn.execute("SELECT status FROM runs ORDER BY id").fetchall() == [("running",), ("done",)]
        assert conn.execute("SELECT COUNT(*) FROM episodes").fetchone()[0] == len(SEEDS)
    conn.close()
    other.close()


def test_writer_records_the_run_and_each_episode(tmp_path, config):
    path = tmp_path / "r.db"
    with ResultsStore(path) as store:
        writer = StoreWriter(store, config_to_dict(config), config.seeds)
        writer.on_run_start(config_to_dict(config), list(config.seeds))
        run = store.runs()[0]
        assert (run.env, run.model, run.backend, run.profile, run.status) == (
            "pendulum", "det_ensemble", "mujoco", "quick", "running")
        assert run.config_hash == config_hash(config) == hash_config(config_to_dict(config))
        assert run.config == json.loads(json.dumps(config_to_dict(config)))
        assert run.seeds == SEEDS and run.device == "cpu"
        assert run.versions["torch"] and run.versions["mujoco"] and run.versions["numpy"] and run.versions["gymnasium"]
        assert run.platform["torch"]["threads"] == torch.get_num_threads() and run.platform["torch"]["blas"]
        assert run.platform["cpu"] and run.platform["torch"]["cpu_capability"] in ("DEFAULT", "AVX2", "AVX512")
        writer.on_episode(event(0, one_step_mse=[np.nan, np.nan]))
        writer.on_episode(event(1, (3.0, 4.0), one_step_mse=[0.5, 0.25]))
        writer.on_run_end(None)
        run = store.runs()[0]
        assert run.status == "done" and run.error is None and run.finished_at >= run.started_at
        assert (run.time_planning, run.time_training, run.time_simulation, run.time_wall) == (1.0, 0.5, 0.25, 2.0)
        eps = store.episodes(run.id)
        np.testing.assert_array_equal(eps.returns, [[1.0, 3.0], [2.0, 4.0]])
        np.testing.assert_array_equal(eps.diagnostics["one_step_mse"], [[np.nan, 0.5], [np.nan, 0.25]])
        np.testing.assert_array_equal(eps.wall, [1.0, 1.0])


def test_a_failed_run_keeps_its_cause_and_its_episodes(tmp_path, config):
    with ResultsStore(tmp_path / "r.db") as store:
        writer = StoreWriter(store, config_to_dict(config), config.seeds)
        writer.on_run_start()
        writer.on_episode(event(0))
        try:
            raise FloatingPointError("NaN in the training loss")
        except FloatingPointError as err:
            writer.on_run_end(err)
        run = store.runs()[0]
        assert run.status == "failed"
        assert "FloatingPointError: NaN in the training loss" in run.error and "Traceback" in run.error
        assert store.episode_count(run.id) == 2


def test_an_episode_is_one_transaction_and_stored_once(tmp_path, config):
    with ResultsStore(tmp_path / "r.db") as store:
        writer = StoreWriter(store, config_to_dict(config), config.seeds)
        writer.on_run_start()
        writer.on_episode(event(0))
        with pytest.raises(sqlite3.IntegrityError):
            writer.on_episode(event(0))  # the same episode again
        with pytest.raises(ValueError, match="3 returns for 2 seeds"):
            writer.on_episode(event(1, (1.0, 2.0, 3.0)))
        with pytest.raises(ValueError, match="diagnostic 'nll' has 1 values for 2 seeds"):
            writer.on_episode(event(1, nll=[0.1]))
        # nothing of the refused episodes was written, not even the first seed's row
        assert store.episode_count(writer.run_id) == 2


def test_read_only_store_refuses_writes_and_missing_files(tmp_path, config):
    path = tmp_path / "r.db"
    with ResultsStore(path) as store:
        StoreWriter(store, config_to_dict(config), config.seeds).on_run_start()
    before = path.read_bytes()
    with ResultsStore(path, readonly=True) as store:
        assert len(store.runs()) == 1
        with pytest.raises(StoreError, match="read-only"):
            store.start_run(cell={"env": "pendulum", "model": "gp", "backend": "mujoco", "profile": "quick"},
                            config={}, seeds=[0])
        with pytest.raises(sqlite3.OperationalError, match="readonly"):
            store._conn.execute("DELETE FROM runs")  # the connection itself is read-only (mode=ro)
    assert path.read_bytes() == before
    with pytest.raises(StoreError, match="does not exist"):
        ResultsStore(tmp_path / "nope.db", readonly=True)
    assert not (tmp_path / "nope.db").exists()
    with pytest.raises(StoreError, match="is a folder"):
        ResultsStore(tmp_path)


def test_a_reader_sees_committed_episodes_while_the_writer_runs(tmp_path, config):
    path = tmp_path / "r.db"
    with ResultsStore(path) as store:
        writer = StoreWriter(store, config_to_dict(config), config.seeds)
        writer.on_run_start()
        writer.on_episode(event(0))
        with ResultsStore(path, readonly=True) as reader:
            assert reader.episode_count(writer.run_id) == 2
            writer.on_episode(event(1))
            assert reader.episode_count(writer.run_id) == 4


def test_statistics_by_hand():
    returns = np.array([[1.0, 2.0, 3.0], [5.0, 6.0, 7.0]])
    mean, se, n = pooled_mean_se(returns)
    assert (mean, n) == (4.0, 6)
    assert se == pytest.approx(np.sqrt(((returns - 4.0) ** 2).sum() / 5) / np.sqrt(6))
    se_seed, low, high, std = seed_statistics(returns)
    assert std == pytest.approx(np.std([2.0, 6.0], ddof=1)) and se_seed == pytest.approx(std / np.sqrt(2))
    assert (low, high) == (2.0, 6.0)  # resampled means of two seeds are 2, 4 or 6 (¼, ½, ¼): the 2.5/97.5 % points
    per_seed = np.random.default_rng(1).normal(size=12)
    _, low, high, _ = seed_statistics(per_seed[:, None])
    draws = np.random.default_rng(0).choice(per_seed, size=(20000, 12)).mean(axis=1)  # a percentile bootstrap by hand
    assert low == pytest.approx(np.quantile(draws, 0.025), abs=0.03)
    assert high == pytest.approx(np.quantile(draws, 0.975), abs=0.03)
    assert all(np.isnan(seed_statistics(returns[:1])))


def test_a_configuration_stored_before_a_setting_existed_reads_with_its_default(tmp_path):
    """Runs written before the authors' choices became options lack those keys; they read with the keys'
    defaults (our earlier readings, what they ran), so bench recognises them as `--variant ours` runs."""
    from mbrl_mujoco.config import config_hash
    from mbrl_mujoco.profiles import AUTHORS_CHOICES, variant_label

    ours = resolve_config("pendulum", "anchored_ensemble", profile="quick", seeds=(0,), device="cpu", variant="ours")
    old = config_to_dict(ours)
    for key in AUTHORS_CHOICES["anchored_ensemble"]:
        *parents, name = key.split(".")
        node = old
        for part in parents:
            node = node[part]
        del node[name]
    cell = {"env": "pendulum", "model": "anchored_ensemble", "backend": "mujoco", "profile": "quick"}
    with ResultsStore(tmp_path / "r.db") as store:
        store.start_run(cell=cell, config=old, seeds=[0])
        (run,) = store.runs()
    assert run.config_hash != config_hash(ours)  # as written
    assert run.identity_hash == config_hash(ours)  # as read
    faithful = resolve_config("pendulum", "anchored_ensemble", profile="quick", seeds=(0,), device="cpu")
    assert run.identity_hash != config_hash(faithful)
    assert variant_label(ours) == "ours"


def test_an_episode_is_one_transaction_for_all_its_seeds(tmp_path, monkeypatch):
    """A failure between the rows of one episode leaves none of them: the store is in autocommit mode, so the
    episode's transaction must be explicit (`with conn:` would open none, and each row would commit alone)."""
    cell = {"env": "pendulum", "model": "gp", "backend": "mujoco", "profile": "quick"}
    with ResultsStore(tmp_path / "r.db") as store:
        run = store.start_run(cell=cell, config=cell, seeds=[0, 1, 2])
        store.add_episode(run, [0, 1, 2], EpisodeEvent(0, np.array([1.0, 2.0, 3.0])))
        bad = EpisodeEvent(1, np.array([1.0, 2.0, 3.0]))
        store._conn.execute("CREATE TRIGGER no_seed_1 BEFORE INSERT ON episodes WHEN NEW.seed = 1 AND NEW.episode = 1"
                            " BEGIN SELECT RAISE(ABORT, 'injected fault'); END")
        with pytest.raises(sqlite3.IntegrityError, match="injected fault"):
            store.add_episode(run, [0, 1, 2], bad)
        assert store.episode_count(run) == 3  # episode 0's three rows; nothing of episode 1
        store._conn.execute("DROP TRIGGER no_seed_1")
        store.add_episode(run, [0, 1, 2], EpisodeEvent(1, np.array([4.0, 5.0, 6.0])))
        assert store.episode_count(run) == 6


def _filled_store(path):
    cell = {"env": "pendulum", "model": "gp", "backend": "mujoco", "profile": "quick"}
    with ResultsStore(path) as store:
        run = store.start_run(cell=cell, config=cell, seeds=[0])
        store.add_episode(run, [0], EpisodeEvent(0, np.array([-1.0])))
        store.finish_run(run)
    return path


def test_a_tampered_schema_is_a_clear_error_naming_the_file(tmp_path):
    path = _filled_store(tmp_path / "r.db")
    with sqlite3.connect(path) as conn:
        conn.execute("ALTER TABLE runs RENAME COLUMN status TO state")
    for readonly in (True, False):
        with pytest.raises(StoreError, match=f"results store {path} is damaged: its table runs lacks the columns status"):
            ResultsStore(path, readonly=readonly)


def test_malformed_json_names_the_file_and_the_run(tmp_path):
    path = _filled_store(tmp_path / "r.db")
    with sqlite3.connect(path) as conn:  # damage that its checksum does not catch (resealed), as in a version 1 store
        conn.execute("UPDATE episodes SET diagnostics_json = '{broken'")
        _seal(conn, "episodes")
    with ResultsStore(path, readonly=True) as store:
        (run,) = store.runs()
        with pytest.raises(StoreError, match=rf"{path} is damaged: run {run.id}, seed 0, episode 0 has a malformed "
                                             "diagnostics_json"):
            store.episodes(run.id)
    with sqlite3.connect(path) as conn:
        conn.execute("UPDATE runs SET config_json = 'nope'")
        _seal(conn, "runs")
    with ResultsStore(path, readonly=True) as store, pytest.raises(StoreError, match="malformed config_json"):
        store.runs()


def test_a_damaged_page_is_refused_on_opening(tmp_path):
    """Bytes of an index page overwritten: SQLite's quick_check finds it and the store is refused by name."""
    path = tmp_path / "r.db"
    cell = {"env": "pendulum", "model": "gp", "backend": "mujoco", "profile": "quick"}
    with ResultsStore(path) as store:
        run = store.start_run(cell=cell, config=cell, seeds=list(range(200)))
        for e in range(20):
            store.add_episode(run, list(range(200)), EpisodeEvent(e, np.arange(200.0)))
    with sqlite3.connect(path) as conn:
        page_size = conn.execute("PRAGMA page_size").fetchone()[0]
        (root,) = conn.execute("SELECT rootpage FROM sqlite_master WHERE name = 'sqlite_autoindex_episodes_1'").fetchone()
    data = bytearray(path.read_bytes())
    start = (root - 1) * page_size
    data[start + 8 : start + 200] = bytes(192)  # the index page's cell pointers
    path.write_bytes(bytes(data))
    with pytest.raises(StoreError, match=f"results store {path} is damaged"):
        ResultsStore(path, readonly=True)
