"""Scale-out through the real entry points on CPU processes: torchrun nodes, exact DDP metrics, kill and
resume under DDP, SLURM's requeue signal, extending a run, init_from, torch.compile, sweeps."""

import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest
import torch
import yaml
from helpers import REPO_ROOT, SMOKE, metrics, run_entry

from cvnets.data.sampler import EpochShuffleSampler
from cvnets.distributed import shard

TWO_EPOCHS = (*SMOKE, "trainer.max_epochs=2")
DDP2 = ("trainer=ddp", "trainer.accelerator=cpu", "trainer.devices=2")
KILL_AT_5 = ("+callbacks.kill._target_=tests.helpers.SigtermAtStep", "+callbacks.kill.step=5")


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory):
    """One single-process smoke run of two epochs: a checkpoint to evaluate and the reference metrics."""
    root = tmp_path_factory.mktemp("scale")
    run_entry("train.py", *TWO_EPOCHS, f"hydra.run.dir={root}/ref", root=root)
    return root, root / "ref"


@pytest.fixture(scope="module")
def ddp_reference(tmp_path_factory):
    """An uninterrupted 2-process DDP run (Lightning's launcher) of two smoke epochs."""
    root = tmp_path_factory.mktemp("ddp")
    run_entry("train.py", *TWO_EPOCHS, *DDP2, f"hydra.run.dir={root}/full", root=root)
    return root / "full"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_shards_are_disjoint_and_cover_the_epoch():
    n, world = 101, 3
    assert sorted(i for r in range(world) for i in shard(n, r, world)) == list(range(n))
    samplers = [EpochShuffleSampler(n, seed=1, rank=r, world_size=world) for r in range(world)]
    for s in samplers:
        s.set_epoch(4)
    drawn = [list(s) for s in samplers]
    assert {len(d) for d in drawn} == {34}  # equal step counts on every rank, as DDP needs
    assert set().union(*map(set, drawn)) == set(range(n))  # the union is the epoch
    assert sum(map(len, drawn)) - n == 1  # padded by one repeat, not more
    single = EpochShuffleSampler(n, seed=1)
    single.set_epoch(4)
    assert [i for k in range(34) for d in drawn for i in d[k : k + 1]][:n] == list(single)


@pytest.mark.slow
def test_torchrun_two_nodes_train_one_run_in_one_dir(tmp_path):
    """Two `torchrun --nnodes=2` node processes (static rendezvous on 127.0.0.1, gloo) train one model
    with debug=smoke (which once lost its limits under trainer=ddp and trained a whole epoch)."""
    port = _free_port()
    env = dict(os.environ, PROJECT_ROOT=str(tmp_path), PYTHONUNBUFFERED="1")

    def node(rank: int) -> list[str]:
        rendezvous = [
            f"--node-rank={rank}",
            "--master-addr=127.0.0.1",
            f"--master-port={port}",
            "--rdzv-id=two",
        ]
        torchrun = [
            sys.executable,
            "-m",
            "torch.distributed.run",
            "--nnodes=2",
            "--nproc-per-node=1",
            *rendezvous,
        ]
        return [
            *torchrun,
            str(REPO_ROOT / "train.py"),
            "trainer=ddp",
            "trainer.devices=1",
            "trainer.num_nodes=2",
            *SMOKE,
        ]

    pipe = {"stdout": subprocess.PIPE, "stderr": subprocess.STDOUT, "text": True}
    nodes = [subprocess.Popen(node(rank), cwd=tmp_path, env=env, **pipe) for rank in range(2)]
    logs = [p.communicate(timeout=300)[0] for p in nodes]
    assert [p.returncode for p in nodes] == [0, 0], logs[0][-3000:] + logs[1][-3000:]
    (run_dir,) = (tmp_path / "outputs" / "classification").iterdir()
    assert run_dir.name == "torchrun-two"
    for name in (
        "model.onnx",
        "metrics.json",
        "checkpoints/best.ckpt",
        "test_predictions.png",
        "config.yaml",
    ):
        assert (run_dir / name).is_file(), name
    assert (run_dir / "train.log").is_file() and (run_dir / "train_rank1.log").is_file()
    assert "MEMBER: 2/2" in logs[1]  # the second node really was rank 1 of this run
    assert "onnx:" in logs[0] and "onnx:" not in logs[1]  # rank 0 alone exports


@pytest.mark.slow
def test_two_nodes_started_by_hand_for_lightnings_launcher_write_one_run(tmp_path):
    """NODE_RANK=0|1 MASTER_ADDR MASTER_PORT on each node, as Lightning documents; one hydra.run.dir."""
    port, run_dir = str(_free_port()), tmp_path / "run"
    command = [
        sys.executable,
        str(REPO_ROOT / "train.py"),
        "trainer=ddp",
        "trainer.devices=1",
        "trainer.num_nodes=2",
    ]
    pipe = {"stdout": subprocess.PIPE, "stderr": subprocess.STDOUT, "text": True}
    nodes = [
        subprocess.Popen(
            [*command, *SMOKE, f"hydra.run.dir={run_dir}"],
            cwd=tmp_path,
            env=dict(os.environ, NODE_RANK=str(rank), MASTER_ADDR="127.0.0.1", MASTER_PORT=port),
            **pipe,
        )
        for rank in range(2)
    ]
    logs = [p.communicate(timeout=300)[0] for p in nodes]
    assert [p.returncode for p in nodes] == [0, 0], logs[0][-3000:] + logs[1][-3000:]
    assert (run_dir / "model.onnx").is_file() and (run_dir / "train_node1.log").is_file()
    without_dir = subprocess.run(
        [*command, *SMOKE], cwd=tmp_path, env=dict(os.environ, NODE_RANK="1"), capture_output=True, text=True
    )
    assert without_dir.returncode == 2 and "hydra.run.dir" in without_dir.stderr


def test_torchrun_without_common_run_name_is_refused(tmp_path):
    env = dict(os.environ, WORLD_SIZE="2", RANK="0", TORCHELASTIC_RUN_ID="none", PROJECT_ROOT=str(tmp_path))
    proc = subprocess.run(
        [sys.executable, str(REPO_ROOT / "train.py"), *SMOKE], env=env, capture_output=True, text=True
    )
    assert proc.returncode == 2 and "--rdzv-id" in proc.stderr and "Traceback" not in proc.stderr


@pytest.mark.slow
def test_ddp_metrics_equal_single_process_on_an_uneven_split(smoke_run):
    """101 test digits on 2 ranks (50 + 51, batches of 16): no padding duplicates, no mean of means."""
    root, ref = smoke_run
    common = (f"ckpt_path={ref}/checkpoints/best.ckpt", "data.test.size=101", "data.batch_size=16")
    run_entry("eval.py", *common, f"hydra.run.dir={root}/eval1", root=root)
    run_entry("eval.py", *common, *DDP2, f"hydra.run.dir={root}/eval2", root=root)
    one, two = metrics(root / "eval1"), metrics(root / "eval2")
    assert one.keys() == two.keys()
    assert {k: v for k, v in one.items() if k != "loss"} == {k: v for k, v in two.items() if k != "loss"}
    assert two["loss"] == pytest.approx(one["loss"], rel=1e-6)


@pytest.mark.slow
def test_ddp_kill_and_resume_ends_like_an_uninterrupted_ddp_run(ddp_reference, tmp_path):
    full = ddp_reference
    assert (full / "train_ddp_process_1.log").is_file()  # Lightning's rank 1 ran, in the same dir
    assert (full / "model.onnx").is_file() and not (full.parent / "outputs").exists()
    proc = run_entry(
        "train.py",
        *TWO_EPOCHS,
        *DDP2,
        *KILL_AT_5,
        f"hydra.run.dir={tmp_path}/killed",
        root=tmp_path,
        check=False,
    )
    saved = tmp_path / "killed/checkpoints/interrupted.ckpt"
    assert proc.returncode != 0 and saved.is_file(), proc.stderr[-3000:]
    assert torch.load(saved, weights_only=True)["global_step"] == 6  # both ranks stopped after step 5
    run_entry(
        "train.py",
        *TWO_EPOCHS,
        *DDP2,
        f"ckpt_path={saved}",
        f"hydra.run.dir={tmp_path}/resumed",
        root=tmp_path,
    )
    assert metrics(tmp_path / "resumed") == metrics(full)


def _srun(tmp_path: Path, *overrides: str, env: dict[str, str]) -> list[subprocess.CompletedProcess]:
    """Two tasks of one SLURM job step on this machine, with the environment srun gives its tasks, in one
    process group (what `scontrol requeue` ends)."""
    port = str(_free_port())
    procs: list[subprocess.Popen] = []
    for rank in range(2):
        task_env = {
            **os.environ, **env, "PROJECT_ROOT": str(tmp_path), "MASTER_PORT": port,
            "SLURM_NODELIST": "127.0.0.1", "SLURM_JOB_ID": "4242", "SLURM_JOB_NAME": "train",
            "SLURM_NTASKS": "2", "SLURM_NTASKS_PER_NODE": "2", "SLURM_NNODES": "1", "SLURM_NODEID": "0",
            "SLURM_PROCID": str(rank), "SLURM_LOCALID": str(rank),
        }  # fmt: skip
        group = procs[0].pid if procs else 0
        command = [sys.executable, str(REPO_ROOT / "train.py"), *overrides]
        pipe = {"stdout": subprocess.PIPE, "stderr": subprocess.STDOUT, "text": True}
        procs.append(subprocess.Popen(command, cwd=tmp_path, env=task_env, process_group=group, **pipe))
    outputs = [p.communicate(timeout=300)[0] for p in procs]
    return [
        subprocess.CompletedProcess(p.args, p.returncode, out) for p, out in zip(procs, outputs, strict=True)
    ]


@pytest.mark.slow
def test_slurm_requeue_under_srun_saves_requeues_and_resumes_in_the_same_dir(ddp_reference, tmp_path):
    """Two srun tasks (DDP through Lightning's SLURM environment) get SIGUSR1 mid-run, as sbatch
    --signal=USR1@90 sends it: both save hpc_ckpt_1.ckpt at the same step and rank 0 calls `scontrol
    requeue`, which ends the job's tasks as SLURM does; the requeued job (same command, same job id) finds
    its dir and ends exactly like an uninterrupted DDP run."""
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    # Records the call, then ends every task of the job (the process group of its caller), as SLURM does.
    scontrol = (
        '#!/bin/sh\ntrap "" TERM\necho "$@" >> "$SCONTROL_LOG"\n'
        'kill -TERM -$(ps -o pgid= -p $PPID | tr -d " ")\n'
    )
    (bin_dir / "scontrol").write_text(scontrol)
    (bin_dir / "scontrol").chmod(0o755)
    env = {"PATH": f"{bin_dir}:{os.environ['PATH']}", "SCONTROL_LOG": str(tmp_path / "scontrol.log")}
    usr1 = (*KILL_AT_5, "+callbacks.kill.signal=SIGUSR1")
    first = _srun(tmp_path, *TWO_EPOCHS, *DDP2, *usr1, env=env)
    run_dir = tmp_path / "outputs/classification/slurm4242"
    assert all(p.returncode != 0 for p in first), first[0].stdout[-3000:]
    assert (run_dir / "hpc_ckpt_1.ckpt").is_file() and (run_dir / "train_rank1.log").is_file()
    assert (tmp_path / "scontrol.log").read_text().split() == ["requeue", "4242"]  # rank 0 alone requeued
    again = _srun(tmp_path, *TWO_EPOCHS, *DDP2, env={**env, "SLURM_RESTART_COUNT": "1"})
    assert [p.returncode for p in again] == [0, 0], again[0].stdout[-3000:]
    assert "requeued SLURM job: resuming from" in again[0].stdout
    assert metrics(run_dir) == metrics(ddp_reference)


def test_extending_a_one_cycle_run_is_refused_before_training(smoke_run, tmp_path):
    root, ref = smoke_run
    last = ref / "checkpoints/last.ckpt"
    proc = run_entry(
        "train.py", *SMOKE, "trainer.max_epochs=3", f"ckpt_path={last}", f"hydra.run.dir={tmp_path}/x",
        root=root, check=False,
    )  # fmt: skip
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "cannot be extended" in proc.stderr and f"init_from={last}" in proc.stderr
    assert not list((tmp_path / "x").glob("checkpoints/*.ckpt"))  # nothing half-made left behind


def test_extending_a_run_without_fixed_schedule_trains_on(tmp_path):
    flat = (*SMOKE, "module.scheduler=null", "export=false")
    run_entry("train.py", *flat, f"hydra.run.dir={tmp_path}/a", root=tmp_path)
    last = tmp_path / "a/checkpoints/last.ckpt"
    run_entry(
        "train.py",
        *flat,
        "trainer.max_epochs=2",
        f"ckpt_path={last}",
        f"hydra.run.dir={tmp_path}/b",
        root=tmp_path,
    )
    assert torch.load(tmp_path / "b/checkpoints/last.ckpt", weights_only=True)["global_step"] == 8


def test_init_from_a_run_rebuilds_the_head_by_class_name(smoke_run, tmp_path):
    root, ref = smoke_run
    run_entry("make_dataset.py", "task=classification", f"out={tmp_path}/digits", "n=200", root=root)
    data = tmp_path / "digits"
    for d in data.iterdir():
        if d.name not in ("0", "1", "9"):
            subprocess.run(["rm", "-r", str(d)], check=True)
    (data / "9").rename(data / "nine")
    proc = run_entry(
        "train.py", *SMOKE, "data=folder", f"data.root={data}", f"init_from={ref}", "export=false",
        f"hydra.run.dir={tmp_path}/ft", root=root,
    )  # fmt: skip
    out = proc.stdout + proc.stderr
    assert "new classes (fresh weights): nine" in out and "not in this data: 2, 3, 4, 5, 6, 7, 8, 9" in out
    ckpt = torch.load(tmp_path / "ft/checkpoints/last.ckpt", weights_only=True)
    assert ckpt["hyper_parameters"]["class_names"] == ["0", "1", "nine"]
    assert 0 < ckpt["global_step"] <= 4  # a new run: one smoke epoch from step 0, not the source's 8

    from cvnets.tasks.base import init_weights
    from cvnets.tasks.classification import ClassificationTask

    source = torch.load(ref / "checkpoints/best.ckpt", weights_only=True)
    task = ClassificationTask(**{**source["hyper_parameters"], "class_names": ["1", "0", "nine"]})
    fresh = task.state_dict()["net.1.classifier.4.weight"].clone()
    init_weights(task, ref)
    head, src = (
        task.state_dict()["net.1.classifier.4.weight"],
        source["state_dict"]["net.1.classifier.4.weight"],
    )
    assert torch.equal(head[0], src[1]) and torch.equal(head[1], src[0]) and torch.equal(head[2], fresh[2])
    assert torch.equal(
        task.state_dict()["net.1.features.0.weight"], source["state_dict"]["net.1.features.0.weight"]
    )


@pytest.mark.slow
def test_compile_trains_tests_and_exports_on_cpu(tmp_path):
    proc = run_entry("train.py", *SMOKE, "module.compile=true", f"hydra.run.dir={tmp_path}/c", root=tmp_path)
    assert "torch.compile" in proc.stdout + proc.stderr
    assert (tmp_path / "c/model.onnx").is_file() and (tmp_path / "c/metrics.json").is_file()
    keys = torch.load(tmp_path / "c/checkpoints/best.ckpt", weights_only=True)["state_dict"]
    assert not any("_orig_mod" in k for k in keys)  # checkpoints load into an eager model


def _sweep_dir(root: Path) -> Path:
    (sweep,) = (root / "outputs" / "classification").glob("multirun_*")
    return sweep


def test_optuna_sweep_optimizes_the_validation_headline(tmp_path):
    run_entry(
        "train.py", "-m", "hparams_search=classification_optuna", "hydra.sweeper.n_trials=3", *SMOKE,
        "test=false", "export=false", root=tmp_path,
    )  # fmt: skip
    sweep = _sweep_dir(tmp_path)
    objectives = [json.loads((sweep / str(i) / "objective.json").read_text()) for i in range(3)]
    assert {o["metric"] for o in objectives} == {"val/accuracy"}
    best = yaml.safe_load((sweep / "optimization_results.yaml").read_text())
    assert best["best_value"] == max(o["value"] for o in objectives)
    assert set(best["best_params"]) == {"module.optimizer.lr", "module.optimizer.weight_decay", "model.width"}
    rows = (sweep / "summary.csv").read_text().splitlines()
    assert len(rows) == 4 and "module.optimizer.lr" in rows[0] and "val/accuracy" in rows[0]
    assert (sweep / "summary.md").is_file() and (sweep / "summary.png").is_file()


def test_submitit_local_sweep_runs_every_point(tmp_path):
    run_entry(
        "train.py", "-m", "hydra/launcher=local_parallel", "module.optimizer.lr=0.001,0.004", *SMOKE,
        "export=false", root=tmp_path,
    )  # fmt: skip
    sweep = _sweep_dir(tmp_path)
    assert (sweep / ".submitit").is_dir()  # the jobs really went through submitit
    assert all((sweep / str(i) / "metrics.json").is_file() for i in range(2))
    table = (sweep / "summary.md").read_text()
    assert "| 0 | 0.001 |" in table and "| 1 | 0.004 |" in table and "test/accuracy" in table


@pytest.mark.skipif(
    torch.cuda.is_available(), reason="this machine has a GPU: the benchmark would measure it"
)
def test_gpu_benchmark_says_plainly_when_there_is_no_gpu():
    proc = subprocess.run(
        [sys.executable, "-m", "benchmarks.gpu"], cwd=REPO_ROOT, capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 0 and "no CUDA GPU here" in proc.stdout and "nothing measured" in proc.stdout


@pytest.mark.parametrize("task", ["classification", "segmentation", "bgs", "detection", "flow"])
def test_every_task_has_a_search_space_over_keys_it_has(task):
    """Each task's Optuna config composes (with -m's sweeper) and names keys that exist in its config."""
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    with initialize_config_dir(str(REPO_ROOT / "configs"), version_base="1.3"):
        cfg = compose("train", overrides=[f"hparams_search={task}_optuna"], return_hydra_config=True)
    sweeper = cfg.hydra.sweeper
    assert sweeper._target_.endswith("OptunaSweeper") and cfg.task_name == task
    assert sweeper.direction == ("minimize" if cfg.headline_mode == "min" else "maximize")
    for key in sweeper.params:
        assert OmegaConf.select(cfg, key, default="MISSING") != "MISSING", key


@pytest.mark.slow
def test_a_sweep_of_ddp_runs_starts_each_jobs_own_ranks(tmp_path):
    """`-m` with trainer=ddp: Lightning's launcher restarts the command line it was given, which in a
    sweep is the whole sweep; each job's ranks must run that job, in its dir, one job after the other."""
    run_entry(
        "train.py", "-m", *DDP2, *SMOKE, "export=false", "module.optimizer.lr=0.001,0.002", root=tmp_path
    )
    sweep = _sweep_dir(tmp_path)  # one sweep dir: no child started a sweep of its own
    for job in ("0", "1"):
        assert (sweep / job / "metrics.json").is_file() and (
            sweep / job / "train_ddp_process_1.log"
        ).is_file()
    assert "| 1 | 0.002 |" in (sweep / "summary.md").read_text()
