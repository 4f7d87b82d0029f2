"""The runner and CLI: every algorithm name trains, same seed → same log, resumable sweeps, clear errors."""

import dataclasses
import json

import pandas as pd
import pytest

from pkpaper.__main__ import main
from pkpaper.agents import evaluate_policy
from pkpaper.envs import CARTPOLE
from pkpaper.recipe import Recipe
from pkpaper.runner import ALGORITHMS, Job, load_agent, load_log, run, sweep
from pkpaper.seeding import EVALUATION, episode_seeds

SHORT = {"sac": dict(start_steps=100, update_after=100, batch_size=32),
         "td3": dict(start_steps=100, update_after=100, batch_size=32),
         "pg": dict(steps_per_epoch=200, train_v_iters=5), "ppo": dict(steps_per_epoch=200, train_v_iters=5, train_pi_iters=5),
         "sb3-sac": dict(learning_starts=100, batch_size=32), "sb3-td3": dict(learning_starts=100, batch_size=32)}


def short_job(algo: str, seed: int = 0, steps: int = 400) -> Job:
    config = dict(SHORT[algo.removeprefix("pk-")])
    if algo.startswith("pk-") and "start_steps" in config:
        del config["start_steps"]
    return Job(CARTPOLE, algo, seed, steps=steps, config=config, eval_every=200, eval_episodes=1)


@pytest.mark.parametrize("algo", ["pg", "ppo", "pk-pg", "pk-ppo"])
def test_on_policy_same_seed_same_log(algo, tmp_path):
    first = pd.read_csv(run(short_job(algo), tmp_path / "a", progress=False))
    second = pd.read_csv(run(short_job(algo), tmp_path / "b", progress=False))
    columns = [c for c in first.columns if c != "wall_time"]
    pd.testing.assert_frame_equal(first[columns], second[columns], check_exact=True)
    assert (first["kind"] == "eval").sum() == 3


@pytest.mark.parametrize("algo", ["pk-sac", "pk-td3"])
def test_a_runs_first_steps_do_not_depend_on_its_budget(algo, tmp_path):
    # the model-knowledge study reads the curve experiment's longer runs up to its own budget
    short = pd.read_csv(run(short_job(algo, steps=400), tmp_path / "short", progress=False))
    long = pd.read_csv(run(short_job(algo, steps=800), tmp_path / "long", progress=False))
    columns = [c for c in short.columns if c != "wall_time"]
    pd.testing.assert_frame_equal(long.loc[long["step"] <= 400, columns].reset_index(drop=True), short[columns],
                                  check_exact=True)


def test_pk_variants_start_at_the_lqr_prior_and_skip_random_warm_up(tmp_path):
    assert Job(CARTPOLE, "pk-sac", 0, 10).hyperparameters().start_steps == 0
    assert Job(CARTPOLE, "sac", 0, 10).hyperparameters().start_steps == 10_000
    assert Job(CARTPOLE, "pk-td3", 0, 10, config={"start_steps": 5}).hyperparameters().start_steps == 5
    # the untrained PK policies are the LQR of the initial (wrong) ψ: same first evaluation
    first_evals = {algo: pd.read_csv(run(short_job(algo, steps=1), tmp_path, progress=False))["return"].iloc[0]
                   for algo in ("pk-sac", "pk-td3", "pk-pg")}
    assert len(set(first_evals.values())) == 1, first_evals


def test_run_writes_log_record_and_policy_and_is_skipped_when_done(tmp_path):
    job = short_job("pk-td3")
    csv = run(job, tmp_path, progress=False)
    stamp = csv.stat().st_mtime_ns
    assert run(job, tmp_path, progress=False) == csv and csv.stat().st_mtime_ns == stamp
    assert not list(tmp_path.rglob("*.tmp"))
    record = json.loads(csv.with_suffix(".json").read_text())
    assert record["job"]["algo"] == "pk-td3" and record["hyperparameters"]["start_steps"] == 0
    assert {"torch", "gymnasium", "mujoco"} <= set(record["versions"])
    assert record["cpu"] and record["blas"] and record["dlqr_kernel"]  # what a run's last digits depend on
    log = load_log(job, tmp_path)
    assert {"psi_masscart", "psi_masspole", "psi_length"} <= set(log.columns)
    # diagnostics on the probe states: the untrained PK actor is its prior, δu = 0
    first = log[log["kind"] == "eval"].iloc[0]
    assert first["residual_rms"] == 0 and first["prior_rms"] > 0
    # the saved actor reproduces the last evaluation
    agent = load_agent(job, tmp_path)
    env = job.make_env()
    again = evaluate_policy(lambda o: agent.act(o, deterministic=True), env, 1,
                            episode_seeds(EVALUATION, job.seed, job.eval_episodes).start)
    assert again["return"] == log[log["kind"] == "eval"]["return"].iloc[-1]


def test_a_finished_run_with_another_protocol_under_the_same_name_is_refused(tmp_path):
    job = short_job("td3", steps=200)
    run(job, tmp_path, progress=False)
    longer = dataclasses.replace(job, steps=400, eval_every=100)
    with pytest.raises(ValueError, match="steps 200 there, 400 here; eval_every 200 there, 100 here"):
        longer.done(tmp_path)
    with pytest.raises(ValueError, match="another job with this name"):
        run(longer, tmp_path, progress=False)
    assert dataclasses.replace(job, config={"batch_size": 50}).done(tmp_path)  # the config is not compared


def test_sweep_runs_the_rest_in_a_pool_and_keeps_finished_runs(tmp_path):
    jobs = [short_job("td3", seed=s, steps=200) for s in (0, 1)]
    done = run(jobs[0], tmp_path, progress=False)
    stamp = done.stat().st_mtime_ns
    paths = sweep(jobs, tmp_path, workers=2, progress=False)
    assert all(p.exists() for p in paths) and done.stat().st_mtime_ns == stamp
    solo = run(jobs[1], tmp_path / "solo", progress=False)
    columns = ["step", "kind", "return", "length"]
    pd.testing.assert_frame_equal(pd.read_csv(paths[1])[columns], pd.read_csv(solo)[columns], check_exact=True)


def test_every_algorithm_trains_from_the_cli(tmp_path, capsys):
    for algo in ALGORITHMS:
        overrides = [f"--set={k}={v}" for k, v in SHORT[algo.removeprefix("pk-")].items()]
        assert main(["train", "--env", CARTPOLE, "--algo", algo, "--steps", "200", "--eval-every", "200",
                     "--eval-episodes", "1", "--out", str(tmp_path), "--quiet", *overrides]) == 0
    assert len(list(tmp_path.rglob("seed0.csv"))) == len(ALGORITHMS)


def test_the_cli_says_in_words_how_k_is_computed(tmp_path, capsys):
    from pkpaper import dlqr
    assert main(["train", "--env", CARTPOLE, "--algo", "pk-td3", "--steps", "10", "--eval-every", "10",
                 "--eval-episodes", "1", "--out", str(tmp_path)]) == 0
    path = "compiled" if dlqr.kernel() == "numba" else "autograd"
    assert f"gain path '{path}': " in capsys.readouterr().out


@pytest.mark.parametrize("argv,message", [
    (["train", "--env", "Nope-v0", "--algo", "sac", "--steps", "10", "--out", "x"], "unknown environment 'Nope-v0'"),
    (["train", "--env", "MountainCarContinuous-v0", "--algo", "pk-sac", "--steps", "10", "--out", "x"], "needs a partial model"),
    (["train", "--env", "Pendulum-v1", "--algo", "sax", "--steps", "10", "--out", "x"], "invalid choice: 'sax'"),
    (["train", "--env", "Pendulum-v1", "--algo", "pg", "--steps", "10", "--out", "x", "--set", "start_steps=0"],
     "VPGConfig has no field(s) ['start_steps']"),
    (["train", "--env", "Pendulum-v1", "--algo", "sac", "--steps", "0", "--out", "x"], "must be a positive integer"),
    (["sweep", "--env", CARTPOLE, "--algo", "sac", "--steps", "10", "--out", "x", "--set", "lr"], "expected KEY=VALUE"),
    (["train", "--env", CARTPOLE, "--algo", "sac", "--steps", "10", "--out", "x", "--seed", "-1"],
     "seed must be an integer in [0, 2**32)"),
    (["sweep", "--env", CARTPOLE, "--algo", "sac", "--steps", "10", "--out", "x", "--seeds", "0", "-3"],
     "seed must be an integer in [0, 2**32)"),
    (["train", "--env", CARTPOLE, "--algo", "sac", "--steps", "10", "--out", "x", "--seed", "one"], "invalid int value"),
    (["sweep", "--env", CARTPOLE, "--algo", "sac", "--steps", "10", "--out", "x", "--backend", "dask"], "invalid choice"),
    (["sweep", "--env", CARTPOLE, "--algo", "sac", "--steps", "10", "--out", "x", "--address", "auto"],
     "--address needs --backend ray"),
    (["reproduce", "--workers", "0"], "must be a positive integer"),
    (["reproduce", "nonsense"], "unknown experiment"),
    (["train", "--env", CARTPOLE, "--algo", "pk-sac", "--steps", "10", "--out", "x", "--set", "residual_penalty=-1"],
     "Recipe.residual_penalty must be ≥ 0, got -1"),
    (["train", "--env", CARTPOLE, "--algo", "sac", "--steps", "10", "--out", "x", "--set", "residual_penalty=0"],
     "belong to the PK recipe; sac has no prior"),
    (["train", "--env", CARTPOLE, "--algo", "td3", "--steps", "10", "--out", "x", "--set", "lr=0"],
     "TD3Config.lr must be > 0, got 0"),
    (["train", "--env", CARTPOLE, "--algo", "td3", "--steps", "10", "--out", "x", "--set", "act_noise=1.5"],
     "TD3Config.act_noise must be in (0, 1], got 1.5"),
    (["train", "--env", CARTPOLE, "--algo", "sac", "--steps", "10", "--out", "x", "--set", "buffer_size=-5"],
     "SACConfig.buffer_size must be an integer ≥ 1, got -5"),
    (["train", "--env", CARTPOLE, "--algo", "ppo", "--steps", "10", "--out", "x", "--set", "steps_per_epoch=0"],
     "PPOConfig.steps_per_epoch must be an integer ≥ 1, got 0"),
])
def test_bad_arguments_get_a_message_not_a_traceback(argv, message, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err


def test_short_ppo_run_learns_on_cartpole(tmp_path):
    """Smoke test of learning: PPO's deterministic return rises by far within four epochs."""
    job = Job(CARTPOLE, "ppo", 0, steps=16_000, eval_every=4000, eval_episodes=3)
    log = pd.read_csv(run(job, tmp_path, progress=False))
    evals = log.query("kind == 'eval'")["return"].to_numpy()
    assert evals[-1] > evals[0] + 200, evals


def test_variants_live_apart_and_are_labelled(tmp_path):
    from pkpaper.experiments.common import with_paper_variants
    from pkpaper.recipe import PAPER_AS_PRINTED

    job = short_job("pk-td3", steps=200)
    jobs = with_paper_variants([job, short_job("td3", steps=200)])
    assert len(jobs) == 3 and jobs[2].variant == "paper" and jobs[2].recipe().calibrate_exploration is False
    assert {k: getattr(jobs[2].recipe(), k) for k in PAPER_AS_PRINTED} == PAPER_AS_PRINTED
    assert jobs[1].recipe() is None
    assert jobs[0].stem(tmp_path).parent.name == "pk-td3" and jobs[2].stem(tmp_path).parent.name == "pk-td3-paper"
    run(jobs[2], tmp_path, progress=False)
    assert not jobs[0].done(tmp_path) and set(load_log(jobs[2], tmp_path)["algo"]) == {"pk-td3-paper"}
    assert set(load_log(jobs[2], tmp_path)["label"]) == {"PK-TD3 (as printed)"}
    labelled = [job, jobs[2], short_job("sac"), Job(CARTPOLE, "pk-pg", 0, 10, variant="ablation-recipe")]
    assert [j.label for j in labelled] == ["PK-TD3", "PK-TD3 (as printed)", "SAC", "PK-PG (ablation-recipe)"]
    with pytest.raises(ValueError, match="variant must be"):
        Job(CARTPOLE, "pk-td3", 0, 10, variant="a/b")


def test_recipe_runs_record_their_calibration(tmp_path):
    record = json.loads(run(short_job("pk-td3", steps=200), tmp_path, progress=False).with_suffix(".json").read_text())
    calibration = record["exploration_calibration"]
    assert record["hyperparameters"]["act_noise"] == 0.1  # the config keeps the stock value; the agent uses σ
    log = pd.read_csv(tmp_path / "pkpaper__CartPoleContinuous-v0" / "pk-td3" / "seed0.csv")
    assert set(log["act_noise"].dropna()) == {calibration["fraction"]}


def test_load_agent_rebuilds_a_pk_actor_with_the_recipe_its_run_recorded(tmp_path):
    job = short_job("pk-td3", steps=200)
    run(job, tmp_path, progress=False)
    record_path = job.stem(tmp_path).with_suffix(".json")
    record = json.loads(record_path.read_text())
    assert load_agent(job, tmp_path).actor.recipe == job.recipe()
    # a run trained under other defaults: its recorded values win over today's
    record["recipe"].update(residual_penalty=0.25, linear_region=False)
    record_path.write_text(json.dumps(record))
    recipe = load_agent(job, tmp_path).actor.recipe
    assert recipe.residual_penalty == 0.25 and not recipe.linear_region and recipe.psi_fit == job.recipe().psi_fit
    # a run recorded before prior_within_exploration existed trained without it; a field it lacks that was added
    # at its neutral default takes that default
    del record["recipe"]["prior_within_exploration"], record["recipe"]["exploration_reference"]
    record_path.write_text(json.dumps(record))
    recipe = load_agent(job, tmp_path).actor.recipe
    assert not recipe.prior_within_exploration and recipe.exploration_reference == Recipe().exploration_reference
    record["recipe"]["retired_field"] = 1.0
    record_path.write_text(json.dumps(record))
    with pytest.raises(ValueError, match=r"recipe field\(s\) \['retired_field'\]"):
        load_agent(job, tmp_path)

