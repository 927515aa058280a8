"""Every sub-command refuses bad arguments before doing any work: a one-line error in
argparse's style, exit code 2, no traceback, nothing written."""

from __future__ import annotations

import pytest

from uav_attitude_env.cli import main


@pytest.fixture()
def paths(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    return {"tmp": tmp_path, "unwritable": blocker / "sub" / "out.json",
            "unwritable_dir": blocker / "sub"}


def _cases(p):
    t = p["tmp"]
    res = str(t / "res.json")
    bad_out, bad_dir = str(p["unwritable"]), str(p["unwritable_dir"])
    return [
        # evaluate
        (["evaluate", "fntsmc", "--out", res, "--workers", "0"], "--workers"),
        (["evaluate", "fntsmc", "--out", res, "--workers", "-3"], "--workers"),
        (["evaluate", "fntsmc", "--out", res, "--batch", "nan"], "--batch"),
        (["evaluate", "nope-policy", "--out", res], "unknown policy 'nope-policy'"),
        (["evaluate", "fntsmc", "--out", res, "--suite", "v9"], "--suite"),
        (["evaluate", "fntsmc", "--out", res, "--entries", "nope"], "unknown entry"),
        (["evaluate", "fntsmc", "--out", res, "--entries"], "at least one entry"),
        (["evaluate", "fntsmc", "--out", res, "--split", "dev"], "--split"),
        (["evaluate", "fntsmc", "--out", bad_out, "--entries", "paper2022"], "--out"),
        (["evaluate", "fntsmc", "--out", str(t), "--entries", "paper2022"], "is a directory"),
        (["evaluate", str(t / "missing_agent"), "--out", res], "does not exist"),
        (["evaluate", "fntsmc", "--out", res, "--address", "1.2.3.4:6379"], "--address needs"),
        # time-suites
        (["time-suites", "--run", "v9:fntsmc"], "--run"),
        (["time-suites", "--run", "v1"], "--run"),
        (["time-suites", "--run", "v1:nope-policy"], "unknown policy 'nope-policy'"),
        (["time-suites", "--workers", "0"], "--workers"),
        # leaderboard
        (["leaderboard", str(t / "none.json"), "--out", str(t / "lb")], "does not exist"),
        (["leaderboard", str(t / "none.json"), "--out", str(t / "lb"), "--metric", "succes"],
         "--metric"),
        # reproduce
        (["reproduce", "paper2022", "--seeds", "5-1", "--out", str(t / "r")], "empty seed range"),
        (["reproduce", "paper2022", "--seeds", "a-b", "--out", str(t / "r")], "--seeds"),
        (["reproduce", "paper2022", "--seeds", "-1", "--out", str(t / "r")], "--seeds"),
        (["reproduce", "paper2022", "--horizon", "0", "--out", str(t / "r")], "--horizon"),
        (["reproduce", "paper2022", "--horizon", "nan", "--out", str(t / "r")], "--horizon"),
        (["reproduce", "paper2022", "--dts", "0,0.01", "--out", str(t / "r")], "--dts"),
        (["reproduce", "paper2022", "--dts", "", "--out", str(t / "r")], "--dts"),
        (["reproduce", "paper2022", "--controllers", "fntsmc,nope", "--out", str(t / "r")],
         "unknown policy"),
        (["reproduce", "paper2022", "--jobs", "0", "--out", str(t / "r")], "--jobs"),
        (["reproduce", "paper2023", "--out", str(t / "r")], "invalid choice"),
        (["reproduce", "paper2022", "--out", bad_dir], "--out"),
        # generate-data / inspect-data
        (["generate-data", "--episodes", "0", "--out", str(t / "d")], "--episodes"),
        (["generate-data", "--episodes", "2", "--out", str(t / "d"), "--set", "horizont=1"],
         "horizont"),
        (["generate-data", "--episodes", "2", "--out", str(t / "d"), "--set", "nokey"],
         "KEY=VALUE"),
        (["generate-data", "--episodes", "2", "--out", str(t / "d"), "--format", "csv"],
         "--format"),
        (["generate-data", "--episodes", "2", "--out", str(t / "d"), "--seed-start", "100000"],
         "test seeds"),
        (["generate-data", "--episodes", "2", "--out", str(t / "d"), "--policy", "nope"],
         "unknown policy"),
        (["generate-data", "--episodes", "2", "--out", bad_dir], "--out"),
        (["generate-data", "--episodes", "2", "--out", str(t / "d"), "--set", "horizon=1",
          "--set", "horizon=2"], "given twice"),
        (["inspect-data", str(t / "missing")], "does not exist"),
        # rollout, benchmark
        (["rollout", "--dt", "0", "--out", str(t / "o")], "--dt"),
        (["rollout", "--dt", "-0.01", "--out", str(t / "o")], "--dt"),
        (["rollout", "--scenario", "nope", "--out", str(t / "o")], "unknown scenario"),
        (["rollout", "--policy", "nope", "--out", str(t / "o")], "unknown policy"),
        (["rollout", "--seed", "-1", "--out", str(t / "o")], "--seed"),
        (["rollout", "--out", bad_dir], "--out"),
        (["benchmark", "--sizes", "0"], "--sizes"),
        (["benchmark", "--sizes", ""], "--sizes"),
        (["benchmark", "--seconds", "nan"], "--seconds"),
        (["benchmark", "--repeats", "0"], "--repeats"),
        (["benchmark", "--scenario", "nope"], "--scenario"),
        # train
        (["train", "--out", str(t / "tr"), "--timesteps", "0"], "--timesteps"),
        (["train", "--out", str(t / "tr"), "--net-arch", "64,x"], "--net-arch"),
        (["train", "--out", str(t / "tr"), "--net-arch", ""], "--net-arch"),
        (["train", "--out", str(t / "tr"), "--recipe", "nope"], "unknown recipe"),
        (["train", "--out", str(t / "tr"), "--algo-kwargs", "[1]"], "JSON object"),
        (["train", "--out", str(t / "tr"), "--algo-kwargs", '{"n_stepz": 1}'], "n_stepz"),
        (["train", "--out", str(t / "tr"), "--residual-scale", "nan"], "--residual-scale"),
        (["train", "--out", str(t / "tr"), "--horizon", "-1"], "--horizon"),
        (["train", "--out", str(t / "tr"), "--scenario", "nope"], "unknown scenario"),
        (["train", "--out", str(t / "tr"), "--dataset", str(t / "missing")], "does not exist"),
        (["train", "--out", bad_dir], "--out"),
        (["train", "--timesteps", "10"], "--out"),
        (["train", "--out", str(t / "tr"), "--framework", "rllib", "--algo", "sac"],
         "supports algo 'ppo' with method 'actor' and layout 'shared'"),
        (["train", "--out", str(t / "tr"), "--framework", "rllib", "--layout", "shared",
          "--frame-stack", "2"], "frame_stack: not supported with framework 'rllib'"),
        (["train", "--out", str(t / "tr"), "--framework", "rllib", "--layout", "shared",
          "--algo-kwargs", '{"target_kl": 0.1}'], "not supported with framework 'rllib'"),
        (["train", "--out", str(t / "tr"), "--num-env-runners", "2"],
         "num_env_runners: only used with framework 'rllib'"),
        (["train", "--out", str(t / "tr"), "--address", "127.0.0.1:1"],
         "--address needs --framework rllib"),
        (["train", "--out", str(t / "tr"), "--framework", "rllib", "--layout", "shared",
          "--address", "nonsense"], "expected HOST:PORT"),
    ]


def test_every_subcommand_refuses_bad_values(paths, capsys):
    tested = 0
    for argv, needle in _cases(paths):
        with pytest.raises(SystemExit) as e:
            main(argv)
        err = capsys.readouterr().err
        assert e.value.code == 2, (argv, err)
        assert needle in err, (argv, err)
        assert "Traceback" not in err, (argv, err)
        lines = [ln for ln in err.splitlines() if ln.strip()]
        assert lines[-1].startswith("uav-attitude"), (argv, err)
        tested += 1
    # nothing was written by any refused command
    written = {p.name for p in paths["tmp"].rglob("*")} - {"a_file"}
    assert not written, written
    assert tested >= 50


def test_train_rllib_without_the_extra_names_the_pip_command(tmp_path, capsys):
    try:
        import ray.rllib  # noqa: F401
        pytest.skip("RLlib is installed here (tests/test_rllib.py covers it)")
    except ImportError:
        pass
    with pytest.raises(SystemExit) as e:
        main(["train", "--framework", "rllib", "--layout", "shared", "--scenario", "ladder-1",
              "--timesteps", "10", "--out", str(tmp_path / "r")])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert "pip install 'uav-attitude-env[rllib]'" in err[-1]
    assert not (tmp_path / "r").exists()
