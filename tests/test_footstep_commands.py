"""A tiny ``crunner train`` run on the footstep env whose policy ``crunner push-eval`` and
``crunner evaluate`` load."""

import json
import shutil

import gymnasium as gym
import pytest
import yaml

import crunner_gym  # noqa: F401  (registers the ids)
from crunner_gym.cli import main
from crunner_gym.config import CONFIG_DIR
from crunner_gym.paths import PRIMITIVE_LIBRARY


@pytest.mark.slow
def test_tiny_train_run_gives_a_policy_push_eval_and_evaluate_load(capsys, tmp_path, monkeypatch):
    hp = tmp_path / "ppo.yml"
    block = yaml.safe_load((CONFIG_DIR / "rl" / "ppo.yml").read_text())["CRunnerFootstepPush-v3"]
    block["env_kwargs"]["max_residual_m"] = 0.05         # an action scale: push-eval must act with it too
    hp.write_text(yaml.safe_dump({"CRunnerFootstepPush-v3": {**block, "n_steps": 32, "batch_size": 32}}))
    out = tmp_path / "run"
    assert main(["train", "--json", "--algo", "ppo", "--env", "CRunnerFootstepPush-v3", "--steps", "64", "--n-envs", "1", "--hyperparams",
                 str(hp), "--eval-freq", "64", "--eval-episodes", "1", "--no-tensorboard", "--no-progress",
                 "--out", str(out)]) == 0
    figures = json.loads(capsys.readouterr().out)
    assert figures["steps"] == 64 and (out / "policy.zip").is_file() and (out / "train.json").is_file()
    made, make = [], gym.make
    monkeypatch.setattr(gym, "make", lambda env_id, **kw: made.append((env_id, kw)) or make(env_id, **kw))
    assert main(["push-eval", "--json", "--no-progress", "--controllers", "mpc-timing+rl", "heuristic+rl",
                 "--policy", str(out / "policy.zip"), "--impulse-max", "0", "--phases", "0.5", "--trials", "1",
                 "--workers", "1", "--out", str(tmp_path / "pe")]) == 0
    res = json.loads(capsys.readouterr().out)
    assert set(res["controllers"]) == {"mpc-timing+rl", "heuristic+rl"} and not res["skipped"]
    assert res["policy_env"] == "CRunnerFootstepPush-v3"
    # the training keywords less the protocol's own (its push, the env's 20 s)
    assert res["policy_env_kwargs"] == {"max_residual_m": 0.05}
    trials = [kw for env_id, kw in made if env_id == "CRunnerFootstepPush-v3" and "step_planner" in kw]
    assert len(trials) == 2 and all(kw["max_residual_m"] == 0.05 and kw["pushes"] is None and "episode_s" not in kw
                                    for kw in trials)
    monkeypatch.undo()
    assert all(row["success_rate"]["+0.0"] is not None for row in res["controllers"].values())
    assert main(["evaluate", "--json", "--no-progress", "--policy", str(out / "best" / "policy.zip"),
                 "--episodes", "1", "--workers", "1", "--out", str(tmp_path / "ev")]) == 0
    ev = json.loads(capsys.readouterr().out)
    assert ev["env"] == "CRunnerFootstepPush-v3" and ev["policy_falls"] is not None and ev["zero_falls"] is not None
    # on the block's env_kwargs, as trained (8 s episodes, one push), not the id's 20 s defaults
    assert ev["env_kwargs"]["episode_s"] == 8.0 and ev["env_kwargs"]["pushes"]["max_pushes"] == 1
    # --env-set: undisturbed on the trained action scale (1e-6: a number, though YAML 1.1 reads a string)
    assert main(["evaluate", "--json", "--no-progress", "--policy", str(out / "policy.zip"), "--episodes", "1",
                 "--workers", "1", "--env-set", "pushes=null", "--env-set", "episode_s=1e0",
                 "--out", str(tmp_path / "ev2")]) == 0
    ev = json.loads(capsys.readouterr().out)
    assert ev["env_kwargs"] == {"episode_s": 1.0, "pushes": None, "max_residual_m": 0.05}
    assert ev["policy_mean_distance_m"] < 0.5          # 1 s of walking, not 8
    # a library path typed on the command line is the working folder's
    shutil.copy(PRIMITIVE_LIBRARY, tmp_path / "lib.npz")
    monkeypatch.chdir(tmp_path)
    assert main(["evaluate", "--json", "--no-progress", "--policy", str(out / "policy.zip"), "--episodes", "1",
                 "--workers", "1", "--env-set", "episode_s=0.5", "--env-set", "library=lib.npz",
                 "--out", str(tmp_path / "ev3")]) == 0
    assert json.loads(capsys.readouterr().out)["env_kwargs"]["library"] == str(tmp_path / "lib.npz")
    monkeypatch.undo()
    for bad, named in (("nope=1", "unexpected keyword argument 'nope'"), ("episode_s", "expects KEY=VALUE"),
                       ("pushes.impulse_min_Ns=x", "must be a number")):
        assert main(["evaluate", "--policy", str(out / "policy.zip"), "--env-set", bad, "--out", str(tmp_path)]) == 2
        assert named in capsys.readouterr().err
    # a policy trained on a changed inner loop: push-eval tries it on that loop or says why not
    run = json.loads((out / "train.json").read_text())
    run["hyperparams"]["env_kwargs"]["controller"] = {"balancer": {"com_damping_ratio": 0.5}}
    (out / "train.json").write_text(json.dumps(run))
    args = ["push-eval", "--json", "--no-progress", "--controllers", "mpc-timing+rl",
            "--policy", str(out / "policy.zip"), "--impulse-max", "0", "--phases", "0.5", "--trials", "1",
            "--workers", "1", "--out", str(tmp_path / "pe2")]
    assert main(args) == 2 and "trained on another controller configuration" in capsys.readouterr().err
    assert main(args + ["--controller-set", "balancer.com_damping_ratio=0.5"]) == 0
    assert json.loads(capsys.readouterr().out)["controllers"]["mpc-timing+rl"]["success_rate"]["+0.0"] == 1.0
