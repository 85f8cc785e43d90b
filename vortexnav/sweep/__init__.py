"""Sweeps: many independent replays (scenarios x seeds x parameters), on a process pool or Dask.

A sweep file (TOML)::

    name = "paper-d-minimum"
    world = "../datasets/worlds/paper.toml"   # taught once per feature seed (relative to file)
    # db = "../runs/paper/db"                 # optional: replay an existing database instead
    scenarios = ["../datasets/scenarios/D.toml"]
    feature_seeds = [1, 2, 3]                 # optional: re-draw the features with these seeds
    seeds = [0]                               # replay seeds (default [0])
    avoidance = [true]                        # optional; [true, false] adds the baseline
    # avoidances = ["vortex", "tentacles"]    # or by name (vortexnav.nav.avoidance.AVOIDANCE)
    switch_rules = ["raw"]                    # optional; vortexnav.nav.SWITCH_RULES: variants
    safety_stop = [false]                     # optional; [false, true] adds the safety stop
    primary_tasks = ["paper"]                 # optional; vortexnav.nav.primary.PRIMARY_TASKS
    # methods = [{ switch_rule = "robust", primary = "lateral" }, {}]  # or chosen (rule, task)
    #                                         # pairs instead of every rule with every task
    max_time_s = 90.0                         # optional time limit of each replay
    vision = "analytic"                       # optional: "rendered" (default) or "analytic"
    image_rate_hz = 0.0                       # optional, analytic only: replay images per s
    log = "light"                             # optional: "full" (default) or "light" recordings
    [params]                                  # optional grids, one list per parameter
    beta = [0.3, 0.45]
    [random_obstacles]                        # optional: scenarios with random boxes on the path
    count = 200                               # number of random scenarios
    boxes = 1                                 # boxes per scenario
    size_x = [0.8, 2.0]                       # extents drawn uniformly [m]
    size_y = [0.4, 1.0]
    offset_m = [-0.3, 0.3]                    # lateral offset of the centre from the path [m]
    seed = 0
    # kind = "boxes"                          # or "wall", "slalom", "gate": vortexnav.world.layouts
    #                                         # or "moving": vortexnav.world.moving_layouts
    # prefix = "random"                       # scenario names: random-0000, random-0001, ...
    # start = 0                               # the first layout (a study split into jobs)

``[[random_obstacles]]`` (an array of such tables) gives several groups of layouts, each with
its own kind, seed and ``prefix`` (distinct prefixes), e.g. walls, slaloms and gates in one
study (``sweeps/variants-random-1000.toml``). A group's layouts depend only on its own table.

Each replay is one task that writes ``<out>/runs/<run_id>/replay.mcap`` and ``metrics.json``.
Re-running a sweep skips the runs whose metrics file exists and whose recording still has the
hash recorded in it, so a killed sweep loses at most the runs in flight; a failing run is
recorded with its error and never stops the sweep. Teaching (one per feature seed) runs in the
same pool, with no barrier: one task teaches a feature draw and replays its first run, the draw's
other runs follow as soon as it is taught. The workers are the pool's persistent processes (one
interpreter start per worker, not per task); the elapsed wall time, the workers and their CPU
time go into ``summary.md`` and ``timing.json``.


The names below are imported on first use."""

from vortexnav.lazy import lazy_exports

_WHERE = {
    "spec": ("SweepSpec", "load_sweep"),
    "plan": (
        "TeachTask",
        "RunTask",
        "run_identity",
        "world_text_with_seed",
        "MAX_RUNS",
        "count_runs",
        "plan",
    ),
    "cache": ("cached_metrics",),
    "worker": ("run_task",),
    "engines": ("check_address", "check_engine_options", "make_executor"),
    "run": ("SweepResult", "result_columns", "task_timeline", "warm_for_fork", "run_sweep"),
}
__all__, __getattr__, __dir__ = lazy_exports(__name__, _WHERE, globals())
