"""The Ray backend of sweeps writes what the process pool writes (run in CI's extra step, which
installs the ``ray`` extra; skipped where Ray is absent)."""

import json

import pandas as pd
import pytest
import torch

from pkpaper.envs import CARTPOLE, DOUBLE_PENDULUM
from pkpaper.runner import Job, sweep

pytest.importorskip("ray", reason="Ray is an optional extra: pip install -e '.[ray]' (CI installs it in its own step)")

JOBS = [Job(CARTPOLE, "pk-td3", 0, 300, eval_every=150, eval_episodes=1),
        Job(CARTPOLE, "td3", 1, 300, eval_every=150, eval_episodes=1)]


def comparable(job: Job, out) -> tuple[pd.DataFrame, dict, dict]:
    stem = job.stem(out)
    log = pd.read_csv(stem.with_suffix(".csv")).drop(columns="wall_time")
    record = json.loads(stem.with_suffix(".json").read_text())
    record.pop("wall_time_s")
    return log, record, torch.load(stem.with_suffix(".pt"), weights_only=True)


def test_ray_sweep_writes_the_pools_files(tmp_path):
    sweep(JOBS, tmp_path / "pool", workers=2, progress=False)
    sweep(JOBS, tmp_path / "ray", workers=2, progress=False, backend="ray")
    for job in JOBS:
        (pool_log, pool_record, pool_actor), (ray_log, ray_record, ray_actor) = (
            comparable(job, tmp_path / "pool"), comparable(job, tmp_path / "ray"))
        pd.testing.assert_frame_equal(pool_log, ray_log)
        assert pool_record == ray_record
        assert pool_actor.keys() == ray_actor.keys() and all(torch.equal(pool_actor[k], ray_actor[k]) for k in pool_actor)


def test_ray_sweep_skips_finished_runs_and_reports_a_failing_one(tmp_path, capsys):
    finished = sweep(JOBS[:1], tmp_path, workers=1, progress=False)[0]
    stamp = finished.stat().st_mtime_ns
    broken = Job(DOUBLE_PENDULUM, "td3", 0, 300, env_kwargs={"protocol": "endless"})
    with pytest.raises(RuntimeError, match="1 of 2 runs failed") as failure:
        sweep([*JOBS, broken], tmp_path, workers=2, progress=True, backend="ray")
    assert "unknown protocol 'endless'" in str(failure.value.__cause__)
    assert finished.stat().st_mtime_ns == stamp  # not redone
    assert JOBS[1].done(tmp_path) and not broken.done(tmp_path)  # the sweep went on past the failure
    assert "FAILED pkpaper/InvertedDoublePendulumQuadratic-v0 td3 seed 0" in capsys.readouterr().out
