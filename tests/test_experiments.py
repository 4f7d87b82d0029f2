"""The experiment pipeline end to end in quick mode (train → summaries), resumability, and the
result helpers the notebooks use."""

import dataclasses
import json
import shutil
import subprocess

import numpy as np
import pandas as pd
import pytest

from pkpaper.envs import CARTPOLE
from pkpaper.experiments import (EXPERIMENTS, STUDIES, cartpole_curves, older_code_runs, other_recipe_runs, reproduce,
                                 sweep_order)
from pkpaper.paths import DATA, runs_folder
from pkpaper.runner import SB3_OWN_CODE_SINCE, TRAINING_CODE_SINCE, Job, recipe_differences


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("quick")
    reproduce(EXPERIMENTS, quick=True, out=out, workers=2, progress=False)
    return out


def test_quick_mode_trains_every_figure_and_writes_its_summaries(quick):
    runs = sorted(p.relative_to(quick / "runs").as_posix() for p in (quick / "runs").rglob("*.csv"))
    assert runs == ["pkpaper__CartPoleContinuous-v0/pk-td3/seed0.csv", "pkpaper__CartPoleContinuous-v0/td3/seed0.csv",
                    "pkpaper__InvertedDoublePendulumQuadratic-v0/pk-td3/seed0.csv",
                    "pkpaper__MecanumTrack-v0/pk-sac/seed0.csv"]
    assert pd.read_csv(quick / "cartpole_lqr.csv")["return"].mean() < 200  # the wrong-ψ LQR fails
    table = pd.read_csv(quick / "idp_cost_table.csv")
    assert set(table["policy"]) == {"lqr", "lqr-rail-aware", "pk-td3"} and len(table) == 9
    parts = pd.read_csv(quick / "idp_cost_table_parts.csv")  # the PK agent taken apart, each part from each start
    assert set(parts["policy"]) == {"pk-td3"} and parts.groupby("part").size().to_dict() == {"initial": 3, "learned-psi": 3}
    idp = pd.read_csv(quick / "runs" / "pkpaper__InvertedDoublePendulumQuadratic-v0" / "pk-td3" / "seed0.csv")
    evals = idp[idp["kind"] == "eval"]
    assert evals["completed"].between(0, 1).all() and (evals["length"] <= 1000).all()  # the balance rate is logged
    tracking = pd.read_csv(quick / "mecanum_tracking.csv")
    assert set(tracking["policy"]) == {"lqr", "pk-sac"} and set(tracking["start"]) == {"upper", "lower"}
    steps = pd.read_csv(quick / "mecanum_trajectories.csv")
    assert len(steps) == tracking["length"].sum()
    np.testing.assert_allclose(steps.groupby(["policy", "start"], sort=False)["cost"].sum().to_numpy(),
                               tracking["cost"].to_numpy(), rtol=1e-4)


def test_rerun_trains_nothing_and_keeps_results(quick):
    before = {p: p.stat().st_mtime_ns for p in (quick / "runs").rglob("*.csv")}
    reproduce(EXPERIMENTS, quick=True, out=quick, workers=2, progress=False)
    assert before == {p: p.stat().st_mtime_ns for p in (quick / "runs").rglob("*.csv")}
    log = pd.read_csv(quick / "reproduce_log.csv")
    assert list(log["runs_trained_now"]) == [4] * len(EXPERIMENTS) + [0] * len(EXPERIMENTS)


def test_every_experiment_and_study_defines_each_run_it_shares_alike():
    # make studies runs them in one invocation, which refuses one run's files under two definitions
    jobs = sweep_order(EXPERIMENTS + STUDIES)
    assert len({job.stem(DATA) for job in jobs}) == len(jobs)


def test_quick_mode_never_writes_into_data_and_names_are_checked():
    with pytest.raises(ValueError, match="never writes into data"):
        reproduce(["cartpole_curves"], quick=True, out=DATA)
    with pytest.raises(ValueError, match="unknown experiment"):
        reproduce(["fig9"], quick=True)


def test_mecanum_parts_trains_the_recipe_less_its_weak_prior_parts_and_evaluates_them_on_real(tmp_path):
    from pkpaper.experiments import mecanum_parts

    reproduce(["mecanum_parts"], quick=True, out=tmp_path, workers=2, progress=False)
    recipes = {job.variant: json.loads(job.stem(runs_folder(tmp_path)).with_suffix(".json").read_text())["recipe"]
               for job in mecanum_parts.jobs(quick=True)}
    assert recipes["no-prior-bound"]["prior_within_exploration"] is False and recipes["no-prior-bound"]["linear_region"]
    assert not recipes["no-linear-region"]["prior_within_exploration"] and not recipes["no-linear-region"]["linear_region"]
    table = pd.read_csv(tmp_path / "mecanum_parts.csv")
    assert set(table["policy"]) == {"lqr", "pk-sac-no-prior-bound", "pk-sac-no-linear-region"}
    assert set(table["start"]) == {"upper", "lower"} and len(table) == 6 and (table["cost"] > 0).all()


def test_a_rerun_names_the_finished_runs_of_older_code_it_keeps(quick, tmp_path):
    shutil.copytree(quick / "runs", runs_folder(tmp_path))
    older = subprocess.run(["git", "rev-parse", f"{TRAINING_CODE_SINCE}^"], capture_output=True, text=True, check=True,
                           cwd=DATA).stdout.strip()  # the parent of the rerun's root
    record = cartpole_curves.jobs(quick=True)[0].stem(runs_folder(tmp_path)).with_suffix(".json")
    record.write_text(json.dumps({**json.loads(record.read_text()), "commit": older}))
    with pytest.warns(UserWarning, match=f"1 finished runs .* older than {TRAINING_CODE_SINCE[:7]}"):
        reproduce(["cartpole_curves"], quick=True, out=tmp_path, workers=1, progress=False)


def test_a_rerun_names_the_finished_runs_of_another_recipe_it_keeps(quick, tmp_path):
    shutil.copytree(quick / "runs", runs_folder(tmp_path))
    pk = next(job for job in cartpole_curves.jobs(quick=True) if job.is_pk and not job.variant)
    record = pk.stem(runs_folder(tmp_path)).with_suffix(".json")
    stored = json.loads(record.read_text())
    assert recipe_differences(pk, runs_folder(tmp_path)) == []
    recipe = {**stored["recipe"], "residual_penalty": stored["recipe"]["residual_penalty"] / 2}
    del recipe["linear_region"]  # a record from before the field existed: trained without it
    record.write_text(json.dumps({**stored, "recipe": recipe}))
    half = stored["recipe"]["residual_penalty"] / 2
    assert recipe_differences(pk, runs_folder(tmp_path)) == [
        f"residual_penalty {half!r} there, {stored['recipe']['residual_penalty']!r} here",
        "linear_region False there, True here"]
    with pytest.warns(UserWarning, match="1 finished runs .* another recipe than their job's today"):
        reproduce(["cartpole_curves"], quick=True, out=tmp_path, workers=1, progress=False)
    assert other_recipe_runs(cartpole_curves.jobs(quick=True), runs_folder(tmp_path)) == [pk]


def _parent(commit: str) -> str:
    return subprocess.run(["git", "rev-parse", f"{commit}^"], capture_output=True, text=True, check=True,
                          cwd=DATA).stdout.strip()


def test_sb3s_own_agents_are_of_the_final_code_from_their_own_root(tmp_path):
    # SB3's own SAC is current from SB3_OWN_CODE_SINCE on, older before it; any PK run, SB3's PK one included, is
    # current only from TRAINING_CODE_SINCE on, which SB3_OWN_CODE_SINCE is older than
    sb3_sac, pk_sb3_sac, pk_sac = (Job(CARTPOLE, algo, 0, 100) for algo in ("sb3-sac", "pk-sb3-sac", "pk-sac"))
    stored = [(sb3_sac, SB3_OWN_CODE_SINCE), (dataclasses.replace(sb3_sac, seed=1), _parent(SB3_OWN_CODE_SINCE)),
              (pk_sb3_sac, SB3_OWN_CODE_SINCE), (pk_sac, SB3_OWN_CODE_SINCE),
              (dataclasses.replace(pk_sac, seed=1), TRAINING_CODE_SINCE)]
    for job, commit in stored:
        stem = job.stem(tmp_path)
        stem.parent.mkdir(parents=True, exist_ok=True)
        stem.with_suffix(".csv").write_text("step\n")
        stem.with_suffix(".json").write_text(json.dumps({"job": dataclasses.asdict(job), "commit": commit}))
    older = older_code_runs([job for job, _ in stored], tmp_path)
    assert older == [stored[1][0], pk_sb3_sac, pk_sac]


def test_the_calibration_cost_study_recomputes_the_calibration_a_run_recorded(tmp_path):
    """The study's recalibration of a job is the one its training recorded (a run trained here through the runner), and a
    record it does not reproduce is refused; the study trains nothing."""
    from pkpaper.experiments import calibration_cost
    from pkpaper.runner import run

    job = Job(CARTPOLE, "pk-td3", 3, 20, eval_every=20, eval_episodes=1)
    run(job, tmp_path, progress=False)
    recorded = json.loads(job.stem(tmp_path).with_suffix(".json").read_text())["exploration_calibration"]
    result = calibration_cost.calibration_of(job)
    calibration_cost.check_reproduced(recorded, result, "run")
    assert result["steps"] > 0 and calibration_cost.calibration_of(Job(CARTPOLE, "td3", 3, 20)) is None
    with pytest.raises(ValueError, match="does not reproduce the stored run's"):
        calibration_cost.check_reproduced({**recorded, "prior_return": recorded["prior_return"] + 1}, result, "run")
    assert calibration_cost.jobs(quick=False) == []
