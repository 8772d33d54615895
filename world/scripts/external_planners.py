#!/usr/bin/env python3
"""Cross-check the shipped PDDL with standard tools.

For generated packs this script
  1. parses world/pddl/disassembly.pddl and each problem with the `pddl` package (a strict
     PDDL 3.1 parser),
  2. solves each problem with Fast Downward (A* + LM-cut, optimal; lazy greedy + h_FF) from the
     `up-fast-downward` wheel, files unchanged,
  3. checks Fast Downward's plans with `unbolt check`, and compares its optimal plan length with
     `unbolt plan --search astar`.

Setup (once):  python3 -m venv .venv && .venv/bin/pip install up-fast-downward pddl
Run:           .venv/bin/python world/scripts/external_planners.py --unbolt target/release/unbolt

pyperplan is not used: it does not support negative preconditions, which the domain needs.
Nothing in CI depends on this script.
"""

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DOMAIN = ROOT / "world" / "pddl" / "disassembly.pddl"

# (screws, rusted, obstacles, mismatched, familiar, seed); A* is skipped above `--astar-max`.
PACKS = [
    (1, 0, 0, 0, 0, 0),
    (1, 1, 0, 0, 0, 0),
    (3, 1, 1, 1, 0, 1),
    (6, 1, 1, 2, 1, 7),
    (8, 1, 2, 2, 1, 3),
    (10, 1, 2, 2, 1, 5),
    (24, 3, 4, 4, 3, 7),
    (48, 6, 8, 9, 6, 7),
]


def fast_downward_driver():
    # Located without importing the package, which would pull in unified-planning.
    import importlib.util

    spec = importlib.util.find_spec("up_fast_downward")
    if spec is None or not spec.submodule_search_locations:
        sys.exit("up-fast-downward is not installed (pip install up-fast-downward)")
    return Path(list(spec.submodule_search_locations)[0]) / "downward" / "fast-downward.py"


def run_fd(driver, problem, search, workdir):
    plan_file = workdir / "fd.plan"
    if plan_file.exists():
        plan_file.unlink()
    started = time.time()
    out = subprocess.run(
        [sys.executable, str(driver), "--plan-file", str(plan_file), str(DOMAIN), str(problem),
         "--search", search],
        cwd=workdir, capture_output=True, text=True, timeout=600,
    )
    wall = time.time() - started
    text = out.stdout + out.stderr
    length = re.search(r"Plan length: (\d+)", text)
    expanded = re.search(r"Expanded (\d+) state", text)
    search_time = re.search(r"Search time: ([0-9.]+)s", text)
    return {
        "length": int(length.group(1)) if length else None,
        "expanded": int(expanded.group(1)) if expanded else None,
        "search_s": float(search_time.group(1)) if search_time else None,
        "wall_s": wall,
        "plan": plan_file if plan_file.exists() else None,
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--unbolt", default=str(ROOT / "target" / "release" / "unbolt"))
    ap.add_argument("--astar-max", type=int, default=10, help="largest pack solved with A*")
    args = ap.parse_args()

    from pddl import parse_domain, parse_problem

    domain = parse_domain(str(DOMAIN))
    print(f"pddl package: domain {domain.name}: {len(domain.actions)} actions, "
          f"requirements {sorted(str(r) for r in domain.requirements)}")
    driver = fast_downward_driver()
    failures = 0
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for screws, rusted, obstacles, mismatched, familiar, seed in PACKS:
            problem = tmp / f"pack{screws}.pddl"
            subprocess.run(
                [args.unbolt, "plan", "--pack", str(screws), "--rusted", str(rusted),
                 "--obstacles", str(obstacles), "--mismatched", str(mismatched),
                 "--familiar", str(familiar), "--seed", str(seed), "--write-problem", str(problem)],
                check=True, capture_output=True,
            )
            parsed = parse_problem(str(problem))
            row = {"screws": screws, "objects": len(parsed.objects)}
            searches = [("lazy_gbfs_ff", "lazy_greedy([ff()], preferred=[ff()])", "gbfs")]
            if screws <= args.astar_max:
                searches.insert(0, ("astar_lmcut", "astar(lmcut())", "astar"))
            for name, fd_search, ours in searches:
                fd = run_fd(driver, problem, fd_search, tmp)
                check = subprocess.run(
                    [args.unbolt, "check", "--problem", str(problem), "--plan", str(fd["plan"])],
                    capture_output=True, text=True,
                ) if fd["plan"] else None
                stats_file = tmp / "ours.json"
                subprocess.run(
                    [args.unbolt, "plan", "--problem", str(problem), "--search", ours,
                     "--stats", str(stats_file)],
                    check=True, capture_output=True,
                )
                stats = json.loads(stats_file.read_text())["search"]
                row[name] = {
                    "fd_length": fd["length"], "fd_expanded": fd["expanded"],
                    "fd_search_s": fd["search_s"],
                    "fd_plan_accepted_by_unbolt_check": check is not None and check.returncode == 0,
                    "unbolt_length": stats["plan_length"], "unbolt_expanded": stats["expanded"],
                    "unbolt_search_ms": round(stats["search_ms"], 3),
                }
                if check is None or check.returncode != 0:
                    failures += 1
                if name == "astar_lmcut" and fd["length"] != stats["plan_length"]:
                    failures += 1
            print(json.dumps(row))
    print("all Fast Downward plans accepted and optimal lengths equal" if failures == 0
          else f"{failures} mismatch(es)")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
