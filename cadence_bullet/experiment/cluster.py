"""Ray: starting or joining a cluster, the data stages' jobs as Ray tasks, the trials on Ray Tune.

Ray runs locally by default (``ray.init`` starts a one-machine cluster with this machine's CPUs)
and joins a running cluster with ``address``; every path a task or trial gets is absolute, so
on a cluster the folders must be on a file system every node mounts at the same place.
"""

from __future__ import annotations

import contextlib
import io
import os
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

from cadence_bullet.errors import CadenceError

SHIMS = Path(__file__).resolve().parent / "shims"


def import_ray():
    """``ray``, imported so that its processes survive this machine's broken ``amdsmi`` (installed
    by zeus without its library, it raises KeyError on import; see shims/amdsmi)."""
    try:
        with contextlib.redirect_stdout(io.StringIO()):  # it prints where its library is missing
            import amdsmi  # noqa: F401
    except ImportError:
        pass
    except Exception:  # the bindings are there but their library is not: Ray must not see them
        sys.modules["amdsmi"] = None  # this process: `import amdsmi` raises ImportError
        paths = [str(SHIMS)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]
        os.environ["PYTHONPATH"] = os.pathsep.join(dict.fromkeys(paths))  # the processes Ray starts
    try:
        import ray
    except ImportError as e:
        raise CadenceError(f"Ray is not installed ({e}); install the package with the README's set-up, "
                           "or run with --no-ray") from None
    return ray


def start_ray(address: str | None = None, num_cpus: int | None = None):
    """Join the cluster at ``address``, or start a local one (``num_cpus``: default all of this
    machine's); returns ``ray``. A cluster that cannot start or be reached is one error line."""
    ray = import_ray()
    if ray.is_initialized():
        return ray
    os.environ.setdefault("RAY_CHDIR_TO_TRIAL_DIR", "0")  # trials read the study's relative folders
    # Ray starts its workers at nice 15: beside any other work they would get a tenth of a core
    os.environ.setdefault("RAY_worker_niceness", "0")
    kwargs = {"log_to_driver": False, "configure_logging": False}
    if address is None:
        kwargs.update(num_cpus=num_cpus or os.cpu_count(), include_dashboard=False,
                      object_store_memory=200 * 2**20)  # the tasks pass file names, not arrays
    try:
        # "local": a new instance even where a cluster started by `ray start` is running or left its address
        ray.init(address=address or "local", **kwargs)
    except Exception as e:  # Ray raises ConnectionError, RuntimeError, TimeoutError, plain Exception
        where = f"the Ray cluster at {address}" if address else "a local Ray instance"
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise CadenceError(f"could not start {where} ({first}); run the study in this process with --no-ray") from None
    return ray


_initialised: dict[str, str] = {}


def _run_job(fn: Callable, init: Callable, initargs: tuple, job) -> int:
    """One data-stage job in a Ray worker: its stage's ``init`` once per worker, then the job."""
    key = repr((init.__module__, init.__qualname__, initargs))
    if _initialised.get("stage") != key:
        init(*initargs)
        _initialised["stage"] = key
    return fn(job)


def ray_job_executor(cpus_per_job: float = 1.0):
    """A :data:`cadence_bullet.data.shards.JobExecutor` that runs each job as a Ray task (each
    job writes its own shard, so the files are the same bytes as a local run's)."""
    ray = import_ray()
    remote = ray.remote(num_cpus=cpus_per_job)(_run_job)

    def execute(fn: Callable, jobs: list, init: Callable, initargs: tuple) -> Iterator[int]:
        pending = [remote.remote(fn, init, initargs, job) for job in jobs]
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            yield ray.get(done[0])

    return execute


def run_on_tune(trial_fn: Callable[[dict], dict], specs: list[dict], storage: Path, name: str,
                cpus_per_trial: float, log=print) -> list[tuple[dict, dict | None, str | None]]:
    """Run ``trial_fn(spec)`` for every spec as a Ray Tune trial of ``cpus_per_trial`` CPUs, as many
    at once as the cluster's CPUs hold. The Tune experiment ``storage/name`` is restored when it
    exists (its finished trials are not rerun; unfinished and failed ones start again, and each
    resumes from its own run folder). Returns, in the order of ``specs``, (spec, the trial's result or
    None, its error or None)."""
    from ray import tune

    trainable = tune.with_resources(lambda config: trial_fn(config["spec"]), {"cpu": cpus_per_trial})
    path = storage.resolve() / name
    if tune.Tuner.can_restore(str(path)):
        log(f"restoring the Ray Tune experiment {path}")
        tuner = tune.Tuner.restore(str(path), trainable, resume_unfinished=True, resume_errored=True)
    else:
        short = lambda trial: f"{trial.config['spec']['policy']}-s{trial.config['spec']['seed']}"  # noqa: E731
        # reuse_actors: a trial runs in the process of one finished before it, not a fresh one that imports
        # torch, SB3 and PyBullet again (the tiny study: 65 -> 34 s, every trial's test results equal)
        tuner = tune.Tuner(trainable, param_space={"spec": tune.grid_search(specs)},
                           tune_config=tune.TuneConfig(trial_name_creator=short, trial_dirname_creator=short,
                                                       reuse_actors=True),
                           run_config=tune.RunConfig(name=name, storage_path=str(storage.resolve()), verbose=0))
    grid = tuner.fit()
    by_run = {}
    for result in grid:
        spec = (result.config or {}).get("spec", {})
        error = None if result.error is None else str(result.error).strip().splitlines()[-1]
        by_run[spec.get("run_dir")] = (spec, None if result.error else result.metrics, error)
    missing = (None, "not among the Ray Tune experiment's trials")
    return [by_run.get(s["run_dir"], (s, *missing)) for s in specs]  # in the order of specs
