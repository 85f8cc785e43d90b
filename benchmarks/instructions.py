"""Instructions, not seconds: what a whole replay call costs, whatever the host is doing.

    python benchmarks/instructions.py [--what textured] [--tree DIR ...] [--work DIR]
                                      [--short 3] [--long 9] [--out reports]

The wall-clock benchmarks move with the host's hour (a shared virtual machine: the same code
and command have read 3.8x and 6.2x real time on one day). This one counts the instructions a
call executes under valgrind's callgrind, which do not depend on what else the host runs: two
counts of the same code and call agree within about half a per cent (the interpreter's and the
loader's share moves a little with the address layout), so two versions of the code can be
compared in any hour, one after the other, to that resolution.

For each source tree (``--tree``, default this checkout; another version: ``git worktree add
DIR REV``), the replay of ``--what`` (``textured``: textured A with the textured world's ORB
database and ``--switch-rule robust``, the image front-end, drawn by the world's own renderer;
``textured-tiny``: the same drawn by the tiny renderer, ``--renderer tiny``, with a teach and
a database of its own; ``rendered``: A with the ideal features;
``analytic``: A with ``--vision analytic``) runs as a whole CLI call twice, with
``--max-time`` ``--short`` and ``--long`` seconds of simulated time. The difference of the
two calls gives the instructions of a step; the rest of the short call is the fixed cost
(start-up, the scene, the database, the recorder's opening and closing, the interpreter's
tear-down). Both are split by the shared object that executes them (pybullet, OpenCV, numpy,
the interpreter, libc, ...), for the main process and the background writer apart.

Needs ``valgrind`` on the PATH (Debian's package). About 2.5 minutes per tree on the default
durations. With ``--out DIR`` the results go to ``DIR/instructions.json`` and
``DIR/instructions.md`` (``instructions-WHAT.*`` for another ``--what``); otherwise the markdown
is printed.
"""

from __future__ import annotations

import argparse
import collections
import json
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import startup

ROOT = Path(__file__).resolve().parent.parent
GROUPS = (
    ("pybullet", "pybullet"),
    ("OpenCV", "cv2"),
    ("numpy", "_multiarray_umath"),
    ("interpreter", "libpython"),
    ("libc", "libc.so"),
)
"""The shared objects the tables name (a substring of the object's file name), in order; the
rest is "other" (libm, OpenBLAS, zlib, the loader, ...)."""


def object_costs(path: Path) -> collections.Counter:
    """Self cost (instructions) per shared object of one callgrind output file: the cost lines
    of each ``ob=`` block, leaving out the inclusive cost lines that follow ``calls=``; their
    sum must be the file's own total."""
    names: dict[str, str] = {}
    cost: collections.Counter = collections.Counter()
    current, skip, total = "?", False, None
    for line in path.read_text(errors="replace").splitlines():
        head = line[:4]
        if line.startswith(("summary:", "totals:")):
            total = int(line.split()[1])
            continue
        if head in ("ob=(", "cob="):
            m = re.match(r"c?ob=\((\d+)\)(?: (.*))?", line)
            if m.group(2):
                names[m.group(1)] = m.group(2)
            if head == "ob=(":
                current = names.get(m.group(1), "?")
        elif line.startswith("calls="):
            skip = True
        elif line[:1].isdigit() or line[:1] in "+-*":
            if skip:
                skip = False
                continue
            parts = line.split()
            if len(parts) >= 2:
                cost[current] += int(parts[1])
    if total is not None and sum(cost.values()) != total:  # the parse missed or doubled lines
        raise SystemExit(f"{path}: objects sum to {sum(cost.values())}, the file says {total}")
    return cost


def grouped(cost: collections.Counter) -> dict[str, int]:
    """``cost`` summed into :data:`GROUPS` and "other"."""
    out = {name: 0 for name, _ in GROUPS} | {"other": 0}
    for obj, n in cost.items():
        base = Path(obj).name
        out[next((name for name, key in GROUPS if key in base), "other")] += n
    return out


def _command(what: str, work: Path, out: Path, seconds: float) -> list[str]:
    if what == "textured":
        db, scn = startup.ensure_textured_db(work), startup.SCEN_TEXTURED_A
        extra = ["--switch-rule", "robust"]
    elif what == "textured-tiny":
        db, scn = startup.ensure_textured_db(work, "tiny"), startup.SCEN_TEXTURED_A
        extra = ["--switch-rule", "robust", "--renderer", "tiny"]
    else:
        db, scn = startup.ensure_db(work), startup.SCEN_A
        extra = ["--vision", "analytic"] if what == "analytic" else []
    return [
        sys.executable, "-m", "vortexnav.cli.main", "replay", "--db", str(db),
        "--scenario", str(scn), "--out", str(out), "--force", "--max-time", f"{seconds:g}",
        *extra,
    ]  # fmt: skip


SUBPACKAGES = {
    "vortexnav.cli": "cli",
    "vortexnav.datasets": "datasets",
    "vortexnav.sweeps": "sweeps",
}
"""The package's folders outside ``vortexnav/`` (pyproject's ``package-dir``)."""

_SHIM = """import importlib.machinery, importlib.util, sys
FOLDERS = {folders!r}
class _TreeFolders:
    @staticmethod
    def find_spec(name, path=None, target=None):
        if name not in FOLDERS:
            return None
        return importlib.util.spec_from_file_location(
            name, FOLDERS[name] + "/__init__.py", submodule_search_locations=[FOLDERS[name]]
        )
sys.meta_path.insert(0, _TreeFolders)
"""


def _env(tree: Path, work: Path) -> dict[str, str]:
    """``startup``'s environment (bytecode cached under ``work``) running ``tree``'s code: its
    ``vortexnav`` first on the path and its folders of :data:`SUBPACKAGES` found by a
    ``sitecustomize`` of ``work`` before an installed checkout's (the calls also run in
    ``tree``: ``python -m`` puts the working folder first on the path)."""
    shim = work / "shim" / _label(tree).replace(" ", "_")
    shim.mkdir(parents=True, exist_ok=True)
    folders = {k: str(tree / v) for k, v in SUBPACKAGES.items()}
    (shim / "sitecustomize.py").write_text(_SHIM.format(folders=folders))
    env = startup._env(work / "pycache")
    env["PYTHONPATH"] = f"{tree}:{shim}"
    env["PYTHONHASHSEED"] = "0"  # the same dict and set orders in every count
    return env


def count(tree: Path, what: str, seconds: float, work: Path) -> dict:
    """One whole call under callgrind: its steps, and the instructions of the main process
    and of its children (the background writer), each by group."""
    out_dir = Path(tempfile.mkdtemp(prefix="callgrind-", dir=work))
    cmd = _command(what, work, out_dir / "run.mcap", seconds)
    vg = ["valgrind", "--tool=callgrind", f"--callgrind-out-file={out_dir}/out.%p"]
    proc = subprocess.Popen(
        vg + cmd, env=_env(tree, work), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True, cwd=tree,
    )  # fmt: skip
    stdout, stderr = proc.communicate()
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed under valgrind:\n{stderr[-2000:]}")
    steps = int(re.search(r"(\d+) steps", stdout).group(1))
    main, children = {}, []
    for f in sorted(out_dir.glob("out.*")):
        g = grouped(object_costs(f))
        if f.name == f"out.{proc.pid}":
            main = g
        else:
            children.append(g)
    shutil.rmtree(out_dir)
    child = {k: sum(c[k] for c in children) for k in main}
    return {"seconds": seconds, "steps": steps, "main": main, "writer": child}


def measure(tree: Path, what: str, short: float, long: float, work: Path) -> dict:
    """Fixed and per-step instructions of ``tree``'s call, from a short and a long one."""
    subprocess.run(  # untimed: compiles the bytecode, makes the database
        _command(what, work, work / "warm.mcap", short), env=_env(tree, work),
        capture_output=True, check=True, cwd=tree,
    )  # fmt: skip
    a, b = (count(tree, what, s, work) for s in (short, long))
    n = b["steps"] - a["steps"]
    res = {"tree": _label(tree), "short": a, "long": b}
    for proc in ("main", "writer"):
        per_step = {k: (b[proc][k] - a[proc][k]) / n for k in a[proc]}
        res[f"{proc}_per_step"] = per_step
        res[f"{proc}_fixed"] = {k: a[proc][k] - per_step[k] * a["steps"] for k in a[proc]}
    return res


def _label(tree: Path) -> str:
    """The tree's commit, "(modified)" when its package differs from it."""
    git = ["git", "-C", str(tree)]
    rev = subprocess.run([*git, "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    dirty = subprocess.run([*git, "status", "--porcelain", "--untracked-files=no", "vortexnav"],
                           capture_output=True, text=True).stdout.strip()  # fmt: skip
    name = rev.stdout.strip() or tree.name
    return f"{name} (modified)" if dirty else name


def markdown(res: dict) -> str:
    """The report: per tree, the main process's instructions per step by group, its fixed
    cost, and the writer's."""
    names = [name for name, _ in GROUPS] + ["other"]
    L = [
        "# Instructions of a whole replay call (`benchmarks/instructions.py`)",
        "",
        f"`{res['what']}`: {res['description']}. Counted by valgrind's callgrind "
        f"({res['valgrind']}), on {res['platform']}, {res['date_utc']}: whole CLI calls of "
        f"{res['short']:g} s and {res['long']:g} s of simulated time; a step is their "
        "difference over the difference of their steps, the fixed cost the rest of the short "
        "call (where the steps of the short call cost more or less than the later ones, the "
        "fixed cost takes the difference: it can come out negative for one object). "
        "Instruction counts do not move with the host's load, so versions compare in "
        "any hour, to about half a per cent (two counts of one version differ by that much); "
        "they are not seconds (a render's memory traffic costs more per instruction than the "
        "interpreter's loop).",
        "",
        "Main process, millions of instructions per step:",
        "",
        "| tree | all | " + " | ".join(names) + " | fixed cost [10⁹] | writer per step |",
        "| --- | ---: | " + " | ".join("---:" for _ in names) + " | ---: | ---: |",
    ]
    for r in res["trees"]:
        ps, fixed, writer = r["main_per_step"], r["main_fixed"], r["writer_per_step"]
        L.append(
            f"| {r['tree']} | {sum(ps.values()) / 1e6:.2f} | "
            + " | ".join(f"{ps[k] / 1e6:.2f}" for k in names)
            + f" | {sum(fixed.values()) / 1e9:.2f} | {sum(writer.values()) / 1e6:.2f} |"
        )
    last = res["trees"][-1]["main_per_step"]
    shares = ", ".join(f"{k} {100 * last[k] / sum(last.values()):.0f} %" for k in names)
    L += ["", f"A step of {res['trees'][-1]['tree']}, by share: {shares}.", ""]
    L += ["Fixed cost of the main process by shared object, 10⁹ instructions:", ""]
    L += ["| tree | " + " | ".join(names) + " |", "| --- |" + " ---: |" * len(names)]
    for r in res["trees"]:
        cells = " | ".join(f"{r['main_fixed'][k] / 1e9:.2f}" for k in names)
        L.append(f"| {r['tree']} | {cells} |")
    first = res["trees"][0]
    for r in res["trees"][1:]:
        step = sum(r["main_per_step"].values()) / sum(first["main_per_step"].values())
        fixed = sum(r["main_fixed"].values()) / sum(first["main_fixed"].values())
        L.append("")
        L.append(f"{r['tree']} against {first['tree']}: {step:.3f}× the instructions per step, "
                 f"{fixed:.3f}× the fixed cost.")  # fmt: skip
    what = "" if res["what"] == "textured" else f" --what {res['what']}"
    L += ["", f"Regenerate: `python benchmarks/instructions.py{what} --out reports` (and "
          "`--tree DIR` for each version to compare, a `git worktree` of it).", ""]  # fmt: skip
    return "\n".join(L)


DESCRIPTIONS = {
    "textured": "rendered replay of textured A, the textured world's ORB database, "
    "`--switch-rule robust` (the image front-end with frame-to-frame tracking), drawn by the "
    "world's own renderer (numpy)",
    "textured-tiny": "the same drawn by the tiny renderer (`--renderer tiny`; its own teach "
    "drive and ORB database)",
    "rendered": "rendered replay of A, ideal features",
    "analytic": "replay of A with `--vision analytic` and its defaults",
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--what", choices=sorted(DESCRIPTIONS), default="textured")
    parser.add_argument(
        "--tree", action="append", type=Path, help="a source tree (repeatable; default: this one)"
    )
    parser.add_argument("--work", type=Path, default=None, help="scratch folder (databases)")
    parser.add_argument("--short", type=float, default=3.0, help="simulated seconds, short call")
    parser.add_argument("--long", type=float, default=9.0, help="simulated seconds, long call")
    parser.add_argument("--out", type=Path, default=None, help="write instructions.{json,md}")
    args = parser.parse_args()
    if shutil.which("valgrind") is None:
        raise SystemExit("valgrind is not on the PATH (Debian: apt-get install valgrind)")
    work = (args.work or Path(tempfile.mkdtemp(prefix="vortexnav-instructions-"))).resolve()
    work.mkdir(parents=True, exist_ok=True)
    version = subprocess.run(["valgrind", "--version"], capture_output=True, text=True)
    import platform

    res = {
        "what": args.what,
        "description": DESCRIPTIONS[args.what],
        "short": args.short,
        "long": args.long,
        "valgrind": version.stdout.strip(),
        "platform": platform.platform(),
        "date_utc": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "trees": [
            measure(t.resolve(), args.what, args.short, args.long, work)
            for t in (args.tree or [ROOT])
        ],
    }
    md = markdown(res)
    if args.out:
        stem = "instructions" if args.what == "textured" else f"instructions-{args.what}"
        (args.out / f"{stem}.json").write_text(json.dumps(res, indent=2) + "\n")
        (args.out / f"{stem}.md").write_text(md)
    print(md)


if __name__ == "__main__":
    main()
