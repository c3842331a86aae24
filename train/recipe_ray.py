"""Recipe trials through Ray: one task per seed, each in its own folder, resuming what is there.

Local by default: a Ray instance of its own on this machine's cores, started and stopped here
(``address="local"``), even when another Ray instance runs on the machine (``ray start --head``), which it
leaves alone. ``address`` (or the RAY_ADDRESS environment variable) connects to a running cluster instead,
where each node needs snaketrack installed and the run folder on shared storage. A trial that fails is
reported and the others go on.
"""

from __future__ import annotations

import os
from pathlib import Path


def _trial(recipe_name: str, run_dir: str, seed: int, overwrite: bool) -> dict:
    from snaketrack.train.recipe import run_recipe
    from snaketrack.train.recipe_config import RECIPES

    return run_recipe(RECIPES[recipe_name], Path(run_dir), seed, overwrite)


def ray_init_arguments(address: str | None, cpus_per_trial: int) -> dict:
    """``ray.init``'s arguments: a cluster `address` (or RAY_ADDRESS) as given, with no resource arguments
    (Ray refuses them when it joins a cluster); else ``address="local"``, which starts an instance of its
    own with this machine's cores instead of joining one that ``ray start`` left running."""
    chosen = address or os.environ.get("RAY_ADDRESS")
    if chosen:
        return {"address": chosen}
    return {"address": "local", "num_cpus": max(os.cpu_count() or 1, cpus_per_trial)}


def run_trials(
    recipe_name: str,
    run_dir: str | Path,
    seeds: tuple[int, ...],
    address: str | None = None,
    cpus_per_trial: int = 2,
    overwrite: bool = False,
    timeout_s: float | None = None,
) -> dict[int, dict | BaseException]:
    """Run the recipe for every seed as a Ray task; per seed its manifest data, or the error it raised.
    `timeout_s` bounds the wait for each trial (None: as long as training takes)."""
    import ray

    from snaketrack.train.recipe import seed_dir

    init = ray_init_arguments(address, cpus_per_trial)
    where = (
        "a Ray instance of its own on this machine"
        if init["address"] == "local"
        else f"Ray at {init['address']}"
    )
    print(f"recipe trials: {len(seeds)} seed(s) on {where}", flush=True)
    ray.init(include_dashboard=False, configure_logging=False, **init)
    try:
        task = ray.remote(num_cpus=cpus_per_trial, max_retries=0)(_trial)
        root = Path(run_dir).resolve()
        refs = {seed: task.remote(recipe_name, str(seed_dir(root, seed)), seed, overwrite) for seed in seeds}
        outcomes: dict[int, dict | BaseException] = {}
        for seed, ref in refs.items():
            try:
                outcomes[seed] = ray.get(ref, timeout=timeout_s)
            except (ray.exceptions.RayError, ray.exceptions.GetTimeoutError) as err:
                outcomes[seed] = err
        return outcomes
    finally:
        ray.shutdown()
