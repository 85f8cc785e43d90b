"""``vortexnav reproduce``: teach -> build-db -> replay A-D -> evaluate, on the shipped world.

The recordings and the database go to a work folder (``runs/paper`` by default, not committed);
the report (metrics, figures, report.md) goes to ``out`` (``reports/paper``, committed).
"""

from __future__ import annotations

import concurrent.futures as cf
import logging
import multiprocessing as mp
import os
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

from vortexnav.errors import OutputExistsError

log = logging.getLogger(__name__)

PAPER_SCENARIOS = ("A", "B", "C", "D")
REPORT_MARKERS = ("report.md", "metrics.json")


def datasets_dir() -> Path:
    """The shipped ``datasets/`` folder of this checkout."""
    return Path(__file__).resolve().parent.parent / "datasets"


@dataclass(frozen=True)
class ReproduceResult:
    out: Path
    work: Path
    evaluation: object  # vortexnav.evaluation.EvaluationResult

    def to_pandas(self):
        return self.evaluation.to_pandas()


def _replay_one(db: str, scenario: str, out: str) -> str:
    from vortexnav.replay import replay

    r = replay(db, scenario, out, force=True, progress=False)
    return f"{Path(scenario).stem}: {r.stop_reason}, e_mean {r.e_mean_px:.1f} px"


def _looks_like_report(path: Path) -> bool:
    return all((path / m).is_file() for m in REPORT_MARKERS)


def reproduce(
    out: str | Path = "reports/paper",
    *,
    work: str | Path = "runs/paper",
    world: str | Path | None = None,
    scenarios: tuple[str | Path, ...] | None = None,
    workers: int | None = None,
    force: bool = False,
    progress: bool | None = None,
) -> ReproduceResult:
    """Run the whole pipeline; returns the evaluation. ``out`` may hold a previous report
    (it is replaced); any other non-empty ``out`` needs ``force``."""
    from vortexnav.database import build_database
    from vortexnav.evaluation import evaluate
    from vortexnav.teach import teach

    out, work = Path(out), Path(work)
    data = datasets_dir()
    world = Path(world) if world else data / "worlds" / "paper.toml"
    scenarios = tuple(
        Path(s) for s in (scenarios or [data / "scenarios" / f"{n}.toml" for n in PAPER_SCENARIOS])
    )
    if out.is_dir() and any(out.iterdir()) and not (force or _looks_like_report(out)):
        raise OutputExistsError(f"{out}: exists, is not empty and is not a report (use --force)")
    work.mkdir(parents=True, exist_ok=True)
    show = None if progress is None else not progress
    total = 3 + len(scenarios)
    with tqdm(total=total, disable=show, desc="reproduce", unit="stage") as bar:
        bar.set_postfix_str("teach")
        teach_file = work / "teach.mcap"
        teach(world, teach_file, force=True, progress=False)
        bar.update(1)
        bar.set_postfix_str("build-db")
        db = build_database(teach_file, work / "db", force=True)
        bar.update(1)
        bar.set_postfix_str("replay")
        outs = [work / f"{s.stem}.mcap" for s in scenarios]
        n = max(1, min(workers or os.cpu_count() or 1, len(scenarios)))
        with cf.ProcessPoolExecutor(n, mp_context=mp.get_context("spawn")) as ex:
            futures = [
                ex.submit(_replay_one, str(db.path), str(s), str(o))
                for s, o in zip(scenarios, outs, strict=True)
            ]
            for f in cf.as_completed(futures):
                log.info("replay %s", f.result())
                bar.update(1)
        bar.set_postfix_str("evaluate")
        result = evaluate(outs, db.path, out, force=True)
        bar.update(1)
    return ReproduceResult(out, work, result)
