"""Issue 20's other classes, each with crafted input that the code before it accepted or
crashed on: the private Ray folder and token (a planted folder, a world-writable one, a
planted token, an importable name), the ray_backend <-> parallel import cycle, training
(negative learning rate, unchecked algo_kwargs, resume from a foreign pickle, overwrite
deleting unrelated files), budgets on products of arguments, one-line errors and Ctrl-C
in the CLIs, control characters in messages, complex actions and unbounded graph weights.

Nothing here needs Ray running (tests/test_ray.py covers the live instance)."""

from __future__ import annotations

import base64
import json
import os
import pickle
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest
from uav_attitude_env.agents.config import _ALGO_KWARG_RULES, ALGO_KWARGS, TrainConfig
from uav_attitude_env.agents.runs import check_resume, save_model

import uav_attitude_env as U
from uav_attitude_env import ray_backend as rb
from uav_attitude_env.batched import BatchedCoopAttitude
from uav_attitude_env.cli.args import guard, printable

CLI = [sys.executable, "-m", "uav_attitude_env.cli"]


class _Result:
    def __init__(self, returncode, stderr):
        self.returncode, self.stderr = returncode, stderr


def _cli(*args, capsys):
    """Run the CLI in this process (as the console script does) and capture stderr."""
    from uav_attitude_env.cli import main

    capsys.readouterr()
    try:
        rc = main([str(a) for a in args])
    except SystemExit as e:
        rc = e.code
    return _Result(rc, capsys.readouterr().err)


def _one_line_error(r, word=""):
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert word in lines[0], lines[0]


# ---------------------------------------------------------------------- Ray folder, token


@pytest.fixture
def tmpdir_env(tmp_path, monkeypatch):
    monkeypatch.setenv("TMPDIR", str(tmp_path))
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", None)
    for k in ("RAY_AUTH_TOKEN", "RAY_AUTH_TOKEN_PATH", "RAY_AUTH_MODE"):
        monkeypatch.delenv(k, raising=False)
    yield tmp_path
    rb._drop_token()


def test_ray_folder_is_private_and_not_importable(monkeypatch):
    import shutil
    import tempfile

    short = Path(tempfile.mkdtemp(prefix="uavt", dir="/tmp"))  # short enough to be used
    monkeypatch.setattr(tempfile, "tempdir", str(short))
    d = rb.ray_temp_dir()
    assert d.parent == short
    assert d.name == f"uav-attitude-ray-{os.getuid()}" and (d.stat().st_mode & 0o777) == 0o700
    # Python started in the temporary folder still imports the project, not the folder
    r = subprocess.run([sys.executable, "-c", "import uav_attitude_env as u; u.parallel_env"],
                       cwd=d.parent, capture_output=True, text=True, timeout=60)
    shutil.rmtree(short)
    assert r.returncode == 0, r.stderr


def test_a_planted_or_opened_ray_folder_is_refused_or_closed(tmp_path):
    name = tmp_path / f"uav-attitude-ray-{os.getuid()}"
    name.mkdir(mode=0o777)
    os.chmod(name, 0o777)  # ours but world-writable: closed to 0700
    assert (rb._private_dir(name).stat().st_mode & 0o777) == 0o700
    name.rmdir()
    (tmp_path / "elsewhere").mkdir()
    name.symlink_to(tmp_path / "elsewhere")  # a symlink planted in its place
    with pytest.raises(RuntimeError, match="not a directory"):
        rb._private_dir(name)
    name.unlink()
    if os.getuid() == 0:  # only root can plant a folder owned by someone else
        name.mkdir(mode=0o700)
        os.chown(name, 12345, 12345)
        with pytest.raises(RuntimeError, match="owned by uid 12345"):
            rb._private_dir(name)


def test_each_private_instance_gets_a_fresh_exclusive_token(tmpdir_env):
    d = rb._private_dir(tmpdir_env / "ray")
    planted = d / "auth_token"  # the old fixed name: another user's token
    planted.write_text("0" * 64)
    stale = d / "auth_token-999999999-dead"  # a token of a process that is gone
    stale.write_text("1" * 64)
    rb._fresh_token(d)
    first = Path(os.environ["RAY_AUTH_TOKEN_PATH"])
    assert first != planted and first.parent == d and not stale.exists()
    assert (first.stat().st_mode & 0o777) == 0o600 and len(first.read_text()) == 64
    rb._drop_token()
    assert not first.exists() and "RAY_AUTH_TOKEN_PATH" not in os.environ
    rb._fresh_token(d)
    assert Path(os.environ["RAY_AUTH_TOKEN_PATH"]) != first  # a new one each time
    rb._drop_token()


def test_ray_backend_does_not_import_parallel():
    code = ("import sys, uav_attitude_env.ray_backend as r, uav_attitude_env.errors as e; "
            "assert 'uav_attitude_env.parallel' not in sys.modules; "
            "import uav_attitude_env.parallel as p; assert p.JobError is e.JobError")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr


# ---------------------------------------------------------------------- training


def test_linear_lr_never_goes_negative_on_a_tiny_budget(tmp_path):
    from uav_attitude_env.agents.train import train

    # one rollout of 2 x 64 steps overshoots a budget of 16: progress_remaining < 0
    cfg = TrainConfig(algo="ppo", layout="centralized", timesteps=16, n_envs=2, seed=3,
                      lr_schedule="linear", out=str(tmp_path / "run"), checkpoint_freq=10**6,
                      scenario_overrides={"horizon": 0.3}, net_arch=[8],
                      algo_kwargs={"n_steps": 64, "batch_size": 64, "n_epochs": 2})
    model = train(cfg, progress=False)
    assert model._current_progress_remaining < 0  # the overshoot really happened
    assert model.lr_schedule(model._current_progress_remaining) == 0.0
    assert all(g["lr"] >= 0 for g in model.policy.optimizer.param_groups)
    assert all(bool(np.isfinite(p.detach().numpy()).all()) for p in model.policy.parameters())


@pytest.mark.parametrize("algo, kw, word", [
    ("ppo", {"n_steps": "many"}, "algo_kwargs.n_steps"),
    ("ppo", {"gamma": 2.0}, "algo_kwargs.gamma"),
    ("ppo", {"learning_rate": None}, "algo_kwargs.learning_rate"),
    ("ppo", {"clip_range": -0.2}, "algo_kwargs.clip_range"),
    ("ppo", {"normalize_advantage": "yes"}, "algo_kwargs.normalize_advantage"),
    ("sac", {"ent_coef": "automatic"}, "algo_kwargs.ent_coef"),
    ("sac", {"buffer_size": 10**12}, "algo_kwargs.buffer_size"),
    ("td3", {"policy_delay": 0.5}, "algo_kwargs.policy_delay"),
    ("ppo", {"no_such": 1}, "unknown key"),
])
def test_algo_kwargs_are_checked_before_work(algo, kw, word):
    with pytest.raises(ValueError, match=word.replace(".", r"\.")):
        TrainConfig(algo=algo, layout="centralized", algo_kwargs=kw)


def test_every_algo_kwarg_has_a_rule_and_sb3_accepts_the_defaults():
    assert set().union(*ALGO_KWARGS.values()) <= set(_ALGO_KWARG_RULES)
    TrainConfig(algo="sac", layout="centralized", algo_kwargs={"ent_coef": "auto_0.1"})


def test_train_cli_reports_a_bad_algo_kwarg_in_one_line(tmp_path, capsys):
    r = _cli("train", "--algo", "ppo", "--layout", "centralized", "--out", str(tmp_path / "o"),
             "--algo-kwargs", '{"n_epochs": [1]}', capsys=capsys)
    _one_line_error(r, "algo_kwargs.n_epochs")
    assert not (tmp_path / "o").exists()


class _Payload:
    def __reduce__(self):
        return (os.system, (f"touch {os.environ['UAV_TEST_MARKER']}",))


def _evil_checkpoint(path: Path, marker: Path) -> Path:
    """An SB3-looking model.zip whose 'data' entry unpickles a command (SB3's format)."""
    os.environ["UAV_TEST_MARKER"] = str(marker)
    blob = base64.b64encode(pickle.dumps(_Payload())).decode()
    path.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("data", json.dumps({"policy_class": {":type:": "x", ":serialized:": blob}}))
    return path


def test_resume_refuses_a_checkpoint_the_run_did_not_write(tmp_path):
    from uav_attitude_env.agents.train import train

    out = tmp_path / "run"
    marker = tmp_path / "pwned"
    cfg = TrainConfig(algo="ppo", layout="centralized", out=str(out))
    outside = _evil_checkpoint(tmp_path / "downloaded" / "model_5_steps.zip", marker)
    inside = _evil_checkpoint(out / "checkpoints" / "model_7_steps.zip", marker)
    for ck, why in ((outside, "outside the run directory"), (inside, "no record")):
        with pytest.raises(ValueError, match=why):
            train(cfg, resume=ck, progress=False)
        with pytest.raises(ValueError, match="--trust-pickle"):
            train(cfg, resume=str(ck), progress=False)
    assert not marker.exists()

    class _Model:  # a run's own checkpoint is recorded; editing it afterwards is caught
        def save(self, p):
            Path(p).write_bytes(b"weights")

    ck = save_model(_Model(), out / "checkpoints" / "model_9_steps.zip", out)
    check_resume(out, ck)
    ck.write_bytes(b"edited!")
    with pytest.raises(ValueError, match="SHA-256 differs"):
        check_resume(out, ck)
    check_resume(out, ck, trust_pickle=True)


def test_overwrite_deletes_only_what_the_run_made(tmp_path):
    from uav_attitude_env.agents.runs import prepare_out

    out = tmp_path / "run"
    mine = {"logs/notes.txt": "keep", "checkpoints/dataset.bin": "keep",
            "best/README": "keep", "paper.pdf": "keep"}
    run = {"config.json": "{}", "model.zip": "x", "agent.json": "{}", "policy.pt": "x",
           "logs/from_000000000/progress.csv": "x", "checkpoints/model_128_steps.zip": "x",
           "checkpoints/vecnormalize_128_steps.json": "{}", "best/agent.json": "{}",
           "best/policy.pt": "x", "checkpoints.json": "{}"}
    for rel, text in {**mine, **run}.items():
        (out / rel).parent.mkdir(parents=True, exist_ok=True)
        (out / rel).write_text(text)
    prepare_out(TrainConfig(out=str(out)), overwrite=True)
    assert all((out / rel).read_text() == "keep" for rel in mine)
    assert not any((out / rel).exists() for rel in run)
    assert not (out / "logs" / "from_000000000").exists()


# ---------------------------------------------------------------------- budgets


def test_batched_env_budget_on_envs_times_followers(monkeypatch):
    monkeypatch.setenv("UAV_ATTITUDE_MAX_MEMORY_GB", "0.01")  # 10 MiB: 4096 x 4 is ~100 MB
    with pytest.raises(ValueError, match=r"num_envs × num_followers = 4096 × 4"):
        BatchedCoopAttitude("paper2022", num_envs=4096)
    BatchedCoopAttitude("paper2022", num_envs=16)  # small batches still build


# The budgets are lowered in these tests so that the code before them (which had none)
# runs small jobs instead of exhausting the machine.


def test_generate_data_budget_on_followers_times_horizon(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("UAV_ATTITUDE_MAX_MEMORY_GB", "0.05")  # ~1.3 GB asked for
    t0 = time.perf_counter()
    r = _cli("generate-data", "--scenario", "ladder-1", "--episodes", "2", "--out",
             str(tmp_path / "d"), "--set", "num_followers=64", "--set", "horizon=20",
             "--no-progress", capsys=capsys)
    _one_line_error(r, "followers × steps")
    assert time.perf_counter() - t0 < 60 and not (tmp_path / "d").exists()


def test_train_and_benchmark_budgets(tmp_path, capsys, monkeypatch):
    from uav_attitude_env.agents.train import train

    monkeypatch.setenv("UAV_ATTITUDE_MAX_MEMORY_GB", "0.01")  # ~70 MB asked for
    cfg = TrainConfig(algo="ppo", layout="shared", n_envs=8, timesteps=16,
                      out=str(tmp_path / "t"), scenario_overrides={"num_followers": 8})
    with pytest.raises(ValueError, match="n_envs × followers"):
        train(cfg, progress=False)
    assert not (tmp_path / "t").exists()
    monkeypatch.setenv("UAV_ATTITUDE_MAX_HOURS", "0.0001")  # 0.36 s; 4 runs of 0.5 s asked
    r = _cli("benchmark", "--seconds", "0.5", "--repeats", "1", capsys=capsys)
    _one_line_error(r, "--seconds")


# ---------------------------------------------------------------------- one-line errors


def _sigint_as_in_a_terminal() -> None:
    """Child pre-exec: Ctrl-C's default disposition, as a shell gives a foreground job. A
    child inherits an ignored SIGINT (a test runner's worker may ignore it), and Python
    then installs no KeyboardInterrupt handler, so the signal would never arrive."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_ctrl_c_exits_130_with_one_line():
    p = subprocess.Popen([*CLI, "benchmark", "--seconds", "20", "--repeats", "5"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         preexec_fn=_sigint_as_in_a_terminal)
    deadline = time.time() + 60
    line = p.stdout.readline()  # the header is printed once imports are done
    assert line, p.stderr.read()
    time.sleep(0.5)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=max(1, deadline - time.time()))
    assert p.returncode == 130, err
    assert err.strip().splitlines() == ["uav-attitude benchmark: interrupted"], err


_POOL_SCRIPT = """
import sys, time
from uav_attitude_env.parallel import run_jobs
def slow(context, job):
    time.sleep(120)
print("go", flush=True)
try:
    run_jobs(slow, range(8), None, workers=2, progress=False, start_method="fork")
except KeyboardInterrupt:
    sys.exit(130)
"""


def test_ctrl_c_ends_the_worker_pool_at_once():
    """The pool's own shutdown waited for every running and queued job (a hang)."""
    p = subprocess.Popen([sys.executable, "-c", _POOL_SCRIPT], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, preexec_fn=_sigint_as_in_a_terminal)
    assert p.stdout.readline() == "go\n"
    time.sleep(1.0)  # the workers are sleeping in their jobs
    t0 = time.perf_counter()
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130 and time.perf_counter() - t0 < 10, err


def test_unexpected_errors_and_control_characters_stay_on_one_line(capsys):
    def boom(args):
        raise KeyError("\x1b[2J\x1b[31mred\nline")

    with pytest.raises(SystemExit) as e:
        guard("prog", boom)(None)
    err = capsys.readouterr().err
    assert e.value.code == 2 and err.count("\n") == 1 and "\x1b" not in err
    assert err.startswith("prog: error: KeyError: ") and "\\x1b[31mred" in err
    assert printable("id\x1b]0;title\x07") == "id\\x1b]0;title\\x07"


def test_inspect_data_on_a_malformed_meta_is_one_line(tmp_path, capsys):
    for text in ("[1, 2]", '{"format": 3}', "{", '{"episodes": "x", "agents": 5}'):
        (tmp_path / "meta.json").write_text(text)
        r = _cli("inspect-data", str(tmp_path), capsys=capsys)
        assert r.returncode in (1, 2) and "Traceback" not in r.stderr, r.stderr
        assert len(r.stderr.strip().splitlines()) <= 1, r.stderr


def test_a_saved_agent_with_a_missing_field_is_one_line_in_evaluate(tmp_path, capsys):
    sys.path.insert(0, str(Path(__file__).parent))
    from test_hostile_agents import good_meta, good_tensors, write_agent

    from uav_attitude_env.task import OBS_DIM

    meta = good_meta(method="residual", actor={"sizes": [OBS_DIM + 3, 8, 3],
                                               "activation": "tanh", "output": "clip"})
    d = write_agent(tmp_path / "agent", meta, good_tensors([OBS_DIM + 3, 8, 3]))
    r = _cli("evaluate", str(d), "--out", str(tmp_path / "r.json"), "--no-progress",
             capsys=capsys)
    _one_line_error(r, "missing field 'residual_scale'")


# ---------------------------------------------------------------------- env inputs


def test_complex_actions_and_huge_graph_weights_are_refused():
    env = U.parallel_env("paper2022")
    env.reset(seed=0)
    for acts in ({a: np.array([0.1 + 1j, 0, 0]) for a in env.agents},
                 {a: [0.1, 0.2j, 0.0] for a in env.agents}):
        with pytest.raises(TypeError, match="actions: complex"):
            env.step(acts)
    v = BatchedCoopAttitude("paper2022", num_envs=2)
    v.reset(seed=0)
    with pytest.raises(TypeError, match="complex"):
        v.step(np.zeros((2, 4, 3), np.complex64))
    A = np.array([[0, 1e9, 0, 0], [1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0.0]])
    with pytest.raises(ValueError, match="weights must be <= 1000"):
        U.parallel_env("paper2022", adjacency=A)
