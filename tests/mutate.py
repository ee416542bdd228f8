"""Mutation testing of the modules whose numbers are published (``make mutate``; not part of ``make test``).

Each module of :data:`TARGETS` is mutated in place by cosmic-ray, one mutant at a time (the file is restored after
each), and the tests that guard it run against every mutant; a mutant they do not kill *survives* and is listed.
The operators are cosmic-ray's core set less the replacements that only make a type error or a mutant equivalent
on floats (bitwise and shift operators, floor division, modulo, power): :data:`EXCLUDED_OPERATORS`.

Usage::

    python tests/mutate.py [--out out/mutate] [--only metrics scoring ...]

writes ``OUT/NAME.toml`` and ``OUT/NAME.sqlite`` per target and prints, per target, the counts and every surviving
mutant as ``file:line operator (function)``; ``OUT/survivors.json`` holds the same list. It needs the ``mutate``
extra (``pip install -e '.[mutate]'``). The mutants are made in a copy of the tree (``OUT/tree``: the files git
tracks, as they are in the working tree, with the package's folders linked where ``pyproject.toml`` maps them),
which the tests import through ``PYTHONPATH``: the working tree is never touched, so work can go on beside it.
A session is resumed where it stopped; ``--fresh`` starts over.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PYTEST = f"{sys.executable} -m pytest -x -q -p no:cacheprovider"

#: name -> (module file, the tests that guard it)
TARGETS: dict[str, tuple[str, tuple[str, ...]]] = {
    "metrics": ("quadsim/simulation/metrics.py", ("tests/test_metrics.py", "tests/test_convergence_times.py")),
    "scoring": (
        "quadsim/campaigns/scoring.py",
        ("tests/test_campaigns.py", "tests/test_metrics.py", "tests/test_scoring_contract.py"),
    ),
    "tasks": ("envs/tasks.py", ("tests/test_task_reward.py", "tests/test_env_modes.py")),
    "bank": ("quadsim/faults/bank.py", ("tests/test_faults.py",)),
    "ftc": ("agents/ftc.py", ("tests/test_ftc.py", "tests/test_ftc_contract.py")),
}
EXCLUDED_OPERATORS = (
    r"core/ReplaceBinaryOperator_.*_(BitOr|BitAnd|BitXor|RShift|LShift|FloorDiv|Mod|Pow)$",
    r"core/ReplaceBinaryOperator_(BitOr|BitAnd|BitXor|RShift|LShift|FloorDiv|Mod|Pow)_.*",
)


def config(module: str, tests: tuple[str, ...]) -> str:
    """cosmic-ray's configuration for mutating ``module`` against ``tests``."""
    excluded = ", ".join(json.dumps(pattern) for pattern in EXCLUDED_OPERATORS)
    return (
        "[cosmic-ray]\n"
        f'module-path = "{module}"\n'
        "timeout = 300.0\n"
        "excluded-modules = []\n"
        f'test-command = "{PYTEST} {" ".join(tests)}"\n\n'
        '[cosmic-ray.distributor]\nname = "local"\n\n'
        f"[cosmic-ray.filters.operators-filter]\nexclude-operators = [{excluded}]\n"
    )


#: The package's folders outside quadsim/ (pyproject.toml's package-dir): linked into the copy's quadsim/.
PACKAGE_DIRS = {"envs": "envs", "agents": "agents", "assets": "assets"}


def copy_tree(dest: Path) -> Path:
    """The files git tracks, as they are in the working tree, copied to ``dest`` (replaced), importable as
    ``quadsim`` from ``dest`` alone."""
    if dest.exists():
        shutil.rmtree(dest)
    files = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True).stdout
    for name in filter(None, files.decode().split("\0")):
        source = ROOT / name
        if source.is_file():
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, dest / name)
    for link, folder in PACKAGE_DIRS.items():
        (dest / "quadsim" / link).symlink_to(Path("..") / folder)
    return dest


def survivors(session: Path) -> tuple[int, list[str]]:
    """(mutants run, the surviving ones as ``file:line operator (function)``) of a finished session."""
    dump = subprocess.run(["cosmic-ray", "dump", str(session)], capture_output=True, text=True, check=True).stdout
    total, out = 0, []
    for line in dump.splitlines():
        job, result = json.loads(line)
        if result is None or result.get("worker_outcome") == "skipped":
            continue
        total += 1
        if result.get("test_outcome") == "survived":
            (m,) = job["mutations"]
            out.append(f"{m['module_path']}:{m['start_pos'][0]} {m['operator_name']} ({m.get('definition_name')})")
    return total, out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="tests/mutate.py", description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "out" / "mutate")
    parser.add_argument("--only", nargs="+", choices=sorted(TARGETS), default=sorted(TARGETS))
    parser.add_argument("--fresh", action="store_true", help="start every session over")
    args = parser.parse_args(argv)
    out = args.out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    tree = copy_tree(out / "tree")
    env = os.environ | {"PYTHONPATH": str(tree)}
    report = {}
    for name in args.only:
        module, tests = TARGETS[name]
        cfg, session = out / f"{name}.toml", out / f"{name}.sqlite"
        cfg.write_text(config(module, tests))
        if args.fresh and session.exists():
            session.unlink()
        if not session.exists():
            subprocess.run(["cosmic-ray", "init", str(cfg), str(session)], cwd=tree, env=env, check=True)
            subprocess.run(["cr-filter-operators", str(session), str(cfg)], cwd=tree, env=env, check=True)
        subprocess.run(["cosmic-ray", "exec", str(cfg), str(session)], cwd=tree, env=env, check=True)
        total, left = survivors(session)
        report[name] = {"module": module, "tests": list(tests), "mutants": total, "survived": left}
        print(f"{name} ({module}): {total} mutants, {len(left)} survived")
        for line in left:
            print(f"  {line}")
    (out / "survivors.json").write_text(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
