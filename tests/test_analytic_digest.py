"""The analytic vision mode keeps its numbers bit for bit through its speed-ups (issue 15).

Sweeps reuse rows across runs (a run's id names its inputs, not the code that made it), and
1000-run analytic studies are compared with each other: a speed-up of the analytic mode must not
move one bit of what it computes. Two committed digests (``tests/digests/analytic.json``) pin it:

- ``features``: :meth:`Simulator.analytic_features` (ids, pixel points, normalized points, pixel
  counts as float64 bytes) at 300 seeded poses on and off the path of scenario D, any pan, with
  the default slab test;
- ``draw``: one draw of the D study (``sweeps/paper-d-minimum-1000.toml``, feature seed 1001, as
  the sweep's worker runs it: analytic teach, build-db, replay of D with light logging, metrics):
  the database's key images, every ``/control`` field and the run's metrics.

The digests were written by running this file as a script, before the speed-ups::

    python tests/test_analytic_digest.py --write

Rewrite them only for a change meant to alter the analytic mode's results, and say so in the
commit (the analytic validation, ``reports/analytic-validation.md``, is then measured again).
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
SCEN_D = ROOT / "datasets" / "scenarios" / "D.toml"
SPEC = ROOT / "sweeps" / "paper-d-minimum-1000.toml"
DIGEST = Path(__file__).resolve().parent / "digests" / "analytic.json"
N_POSES = 300


def _sha(*arrays) -> str:
    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(str(a.dtype).encode() + str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def features_digest() -> dict:
    """{"frames", "seen", "sha256"} of the analytic features at ``N_POSES`` seeded poses."""
    from vortexnav.sim.simulator import Simulator
    from vortexnav.world import load_scenario

    scn = load_scenario(SCEN_D)
    rng = np.random.default_rng(20261215)
    h = hashlib.sha256()
    seen = 0
    with Simulator(scn.world, scn.obstacles, camera=False) as sim:
        for _ in range(N_POSES):
            s, lat, phi = rng.uniform(0, 60), rng.uniform(-2.5, 2.5), rng.uniform(-1.6, 1.6)
            sim.reset_on_path(s, lat, phi)
            f = sim.analytic_features()
            seen += len(f.ids)
            h.update(
                _sha(
                    np.asarray(f.ids, dtype=np.int64),
                    np.asarray(f.uv, dtype=np.float64),
                    np.asarray(f.XY, dtype=np.float64),
                    np.asarray(f.n_pixels, dtype=np.float64),
                ).encode()
            )
    return {"frames": N_POSES, "seen": seen, "sha256": h.hexdigest()}


def draw_digest(work: Path) -> dict:
    """One draw of the D study, as the sweep's worker runs it: {"keys", "control", "metrics"}."""
    from vortexnav.database import load_database
    from vortexnav.io.reader import Recording
    from vortexnav.sweep import _teach_and_run, load_sweep, plan

    spec = load_sweep(SPEC)
    teach_tasks, runs = plan(spec, work)
    task = teach_tasks[0]
    first = next(r for r in runs if r.db_dir == task.db_dir)
    status, row = _teach_and_run(task, spec.world.read_text(encoding="utf-8"), first)
    assert status["status"] == "ok" and row["status"] == "ok", row.get("error")
    db = load_database(task.db_dir)
    keys = _sha(
        np.asarray([k.t_ns for k in db.keys], dtype=np.int64),
        np.asarray([k.pose for k in db.keys], dtype=np.float64),
        np.concatenate([np.asarray(k.ids, dtype=np.int64) for k in db.keys]),
        np.concatenate([np.asarray(k.uv_px, dtype=np.float64).reshape(-1) for k in db.keys]),
        np.concatenate([np.asarray(k.XY, dtype=np.float64).reshape(-1) for k in db.keys]),
    )
    with Recording(Path(first.run_dir) / "replay.mcap") as rec:
        msgs = [(t, m) for _, t, m in rec.messages(["/control"])]
    control = {"t_ns": _sha(np.asarray([t for t, _ in msgs], dtype=np.int64))}
    for name in msgs[0][1]:
        control[name] = _sha(np.asarray([float(m[name]) for _, m in msgs], dtype=np.float64))
    metrics = json.loads(
        json.dumps({k: row[k] for k in sorted(row) if k not in ("cached", "error")}, default=str)
    )
    return {
        "feature_seed": task.feature_seed,
        "n_keys": db.n_keys,
        "keys": keys,
        "steps": len(msgs),
        "control": control,
        "metrics": metrics,
    }


def test_analytic_features_are_bit_identical_to_the_committed_digest():
    want = json.loads(DIGEST.read_text())["features"]
    assert features_digest() == want


@pytest.mark.slow
def test_a_d_study_draw_is_bit_identical_to_the_committed_digest(tmp_path):
    want = json.loads(DIGEST.read_text())["draw"]
    got = draw_digest(tmp_path / "sweep")
    changed = [k for k in ("feature_seed", "n_keys", "keys", "steps") if got[k] != want[k]]
    changed += [f"/control.{k}" for k, v in want["control"].items() if got["control"].get(k) != v]
    changed += [
        f"metrics.{k}"
        for k, v in want["metrics"].items()
        if k != "run_id" and got["metrics"].get(k) != v
    ]
    assert not changed, "changed since the committed digest: " + ", ".join(changed)


def _write(target: Path = DIGEST) -> None:  # pragma: no cover - run by hand, see the docstring
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        out = {"features": features_digest(), "draw": draw_digest(Path(tmp) / "sweep")}
    target.write_text(json.dumps(out, indent=1, sort_keys=True) + "\n")


if __name__ == "__main__":  # pragma: no cover
    if sys.argv[1:2] == ["--write"] and len(sys.argv) <= 3:
        _write(Path(sys.argv[2]) if len(sys.argv) == 3 else DIGEST)
    else:
        sys.exit("usage: python tests/test_analytic_digest.py --write [FILE]")
