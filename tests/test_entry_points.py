"""Every command a user can type starts: `--help` exits 0 and prints a usage line, each in its own process.

The commands are collected, not listed, so a new one is covered when it is added: the console scripts of
pyproject.toml's `[project.scripts]` (run as installed next to this interpreter), every `scripts/*.py`, and
every module of the package that `python -m` can run (a module with a `__main__` guard, a package with a
`__main__.py` or a guard in its `__init__.py`). LeRobot's own commands are run with our registered types
selected, and their help must show that type's config class: LeRobot prints usage, and exits 0, even for a
type it does not know. Each command is a real process started exactly as a user types it (the installed
console script, `python scripts/x.py`, `python -m module`), two at a time; every failure is reported.
"""

import ast
import os
import re
import subprocess
import sys
import tomllib
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PACKAGE = REPO / "lerobot_baat"
BIN = Path(sys.executable).parent
ENV = {"HF_HUB_OFFLINE": "1", "MUJOCO_GL": "egl", "OMP_NUM_THREADS": "1"}
TIMEOUT_S = 120  # one `--help`; an import of torch and LeRobot takes seconds
WORKERS = 2
NOISE = re.compile(r"torchcodec|libav|FFmpeg|load_library|ctypes|_dlopen|direct cause|Could not load")

# LeRobot command -> {its config field: our type name selected there}; the help must show each type's class.
LEROBOT_COMMANDS = {
    "lerobot-train": {"policy": "baat", "scheduler": "baat_two_stage", "env": "metaworld_state"},
    "lerobot-eval": {"policy": "mlp_bc", "env": "aloha_state"},
    "lerobot-rollout": {"robot": "baat_sim"},
}


def console_scripts() -> list[list[str]]:
    """The installed `[project.scripts]` files, run as a user runs them (through their shebang line)."""
    scripts = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["scripts"]
    return [[str(BIN / name)] for name in sorted(scripts)]


def script_files() -> list[list[str]]:
    return [[sys.executable, str(path)] for path in sorted((REPO / "scripts").glob("*.py"))]


def has_main_guard(path: Path) -> bool:
    """Whether the module has a top-level `if __name__ == "__main__":`."""
    for node in ast.parse(path.read_text(), filename=str(path)).body:
        test = node.test if isinstance(node, ast.If) else None
        if (isinstance(test, ast.Compare) and isinstance(test.left, ast.Name) and test.left.id == "__name__"
                and any(isinstance(c, ast.Constant) and c.value == "__main__" for c in test.comparators)):
            return True
    return False


def runnable_modules() -> list[str]:
    """The dotted names `python -m` is given for the package's entry modules."""
    names = set()
    for path in PACKAGE.rglob("*.py"):
        parts = path.relative_to(REPO).with_suffix("").parts
        if path.name in ("__init__.py", "__main__.py"):
            if path.name == "__main__.py" or has_main_guard(path):
                names.add(".".join(parts[:-1]))
        elif has_main_guard(path):
            names.add(".".join(parts))
    return sorted(names)


def python_modules() -> list[list[str]]:
    return [[sys.executable, "-m", name] for name in runnable_modules()]


def lerobot_commands() -> list[list[str]]:
    return [[str(BIN / command)] + [f"--{field}.type={name}" for field, name in types.items()]
            for command, types in LEROBOT_COMMANDS.items()]


def lerobot_headers() -> list[list[str]]:
    """Per LeRobot command, the section its help prints for each selected type: "BAATConfig ['policy']"."""
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.envs.configs import EnvConfig
    from lerobot.optim.schedulers import LRSchedulerConfig
    from lerobot.robots.config import RobotConfig

    import lerobot_policy_baat  # noqa: F401  (registers our types, as the commands do themselves)

    bases = {"policy": PreTrainedConfig, "scheduler": LRSchedulerConfig, "env": EnvConfig,
             "robot": RobotConfig}
    return [[f"{bases[field].get_choice_class(name).__name__} ['{field}']" for field, name in types.items()]
            for types in LEROBOT_COMMANDS.values()]


def run_help(argv: list[str], cwd: Path) -> dict:
    """`argv --help` in its own process, killed after TIMEOUT_S."""
    try:
        done = subprocess.run([*argv, "--help"], cwd=cwd, env={**os.environ, **ENV}, capture_output=True,
                              text=True, timeout=TIMEOUT_S)
    except subprocess.TimeoutExpired as err:
        return {"timed_out": True, "returncode": None, "stdout": err.stdout or "", "stderr": err.stderr or ""}
    return {"timed_out": False, "returncode": done.returncode, "stdout": done.stdout, "stderr": done.stderr}


def failure(argv: list[str], result: dict, must_print: list[str]) -> str | None:
    """None when it exited 0 printing "usage" and every string of `must_print`; else what went wrong."""
    shown = " ".join(Path(a).name if a.startswith("/") else a for a in [*argv, "--help"] if a != sys.executable)
    if result["timed_out"]:
        return f"{shown}: no exit within {TIMEOUT_S} s"
    missing = [s for s in must_print if s not in result["stdout"]]
    if "usage" not in result["stdout"].lower():
        missing.insert(0, "usage")
    if result["returncode"] == 0 and not missing:
        return None
    # LeRobot logs a long torchcodec fallback traceback on machines without FFmpeg: it is not the error.
    lines = [ln for ln in (result["stdout"] + result["stderr"]).splitlines() if not NOISE.search(ln)]
    tail = "\n    ".join(lines[-15:])
    return (f"{shown}: exit code {result['returncode']} (expected 0), missing from stdout {missing}\n"
            f"    {tail}")


def test_collection_finds_the_known_entry_points():
    """The collectors see what they must: an empty list would make the test below pass vacuously."""
    assert "lerobot-baat-policy-server" in {Path(c[0]).name for c in console_scripts()}
    assert "compare_metaworld.py" in {Path(c[-1]).name for c in script_files()}
    modules = runnable_modules()
    assert {"lerobot_baat.policy.server", "lerobot_baat.benchmark.replay_sr"} <= set(modules), modules
    assert "lerobot_baat.benchmark.compare" in modules, "the compare package's `python -m` entry"


def test_every_entry_point_prints_its_help(tmp_path):
    scripts = console_scripts()
    not_installed = [Path(argv[0]).name for argv in scripts if not Path(argv[0]).is_file()]
    assert not not_installed, f"not installed next to {sys.executable}: {not_installed} (pip install -e .)"
    commands = scripts + script_files() + python_modules() + lerobot_commands()
    with ThreadPoolExecutor(WORKERS) as pool:
        results = list(pool.map(lambda argv: run_help(argv, tmp_path), commands))
    headers = lerobot_headers()
    must_print = [[] for _ in range(len(commands) - len(headers))] + headers
    failures = [f for argv, result, must in zip(commands, results, must_print)
                if (f := failure(argv, result, must)) is not None]
    assert not failures, f"{len(failures)} of {len(commands)} entry points failed:\n" + "\n".join(failures)
