"""``python -m benchmarks``: every benchmark script of this folder, one Markdown report.

    python -m benchmarks [--out out/bench] [--quick] [--only NAME ...]

Each script runs in its own subprocess (``python benchmarks/NAME.py ...``: a crash or a timeout
costs that section only, and no benchmark warms another's caches), writes its JSON (and PNG)
into ``--out``, and its printed table goes into ``report.md`` beside the machine, the versions,
the date, the load average before and after, and each exact command. ``--quick`` runs each with
fewer cycles, seeds or repetitions (a smoke test, not numbers to quote).
"""
from __future__ import annotations

import argparse
import datetime
import importlib.metadata
import os
import platform
import shlex
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


@dataclass(frozen=True)
class Benchmark:
    name: str  # the script benchmarks/NAME.py
    what: str
    args: tuple[str, ...] = ()  # beyond the output paths
    quick: tuple[str, ...] = ()
    json_flag: str = "--json"
    plot: bool = False  # takes --plot PATH (a PNG the report links)
    timeout_s: float = 3600.0
    output: str = "{name}.json"  # what json_flag names, inside --out
    needs_env: str | None = None  # not run unless this environment variable is set (its data)
    in_quick: bool = True  # False: not run with --quick (minutes whatever its arguments)


BENCHMARKS = (
    Benchmark("lower_level", "one lower-level MPCC solve per backend on the recorded inputs of a closed-loop "
              "left-turn and overtake episode, beside the fair plain nlpsol + ipopt baseline",
              quick=("--scenarios", "left-turn", "--cycles", "8"), plot=True),
    Benchmark("timing", "the full hierarchical cycle per scenario, closed loop (the paper's Fig. 12)",
              quick=("--seeds", "1", "--scenarios", "shared-control"), plot=True),
    Benchmark("upper_level", "one upper-level plan and its stages; the reference path's fit forms",
              quick=("--reps", "20"), json_flag="--out"),
    Benchmark("env_speed", "env steps per second beside highway-env's intersection-v1", quick=("--steps", "60")),
    Benchmark("xodr_load", "OpenDRIVE map load and conversion (and carla's lane centres when installed)",
              quick=("--repeat", "1")),
    Benchmark("cold_start", "time to the first planning cycle in a fresh process on an empty solver cache",
              args=("--runs", "2"), quick=("--runs", "1")),
    Benchmark("commonroad", "hmpc beside CommonRoad's reactive planner on the CommonRoad scenarios of "
              "$HMPC_COMMONROAD_DIR", json_flag="--out", output="{name}", needs_env="HMPC_COMMONROAD_DIR",
              in_quick=False),
    Benchmark("sweep_throughput", "sweep episodes per minute on 1 and 2 workers and on Ray, and Ray's overhead "
              "per episode against the pool's in alternating rounds (the sweep engine's script)",
              quick=("--episodes", "1", "--rounds", "1", "--no-ray", "--set", "duration=3")),
)


@dataclass
class Outcome:
    bench: Benchmark
    command: list[str]
    seconds: float
    returncode: int | None  # None: not run
    stdout: str
    stderr: str
    note: str = ""
    plot: Path | None = None


def _version(dist: str) -> str:
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return "not installed"


def machine() -> dict[str, str]:
    cpu = platform.processor() or "?"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        mem = next(int(x.split()[1]) for x in Path("/proc/meminfo").read_text().splitlines() if x.startswith("MemTotal"))
        memory = f"{mem / 2 ** 20:.1f} GiB"
    except (OSError, StopIteration, ValueError):
        memory = "?"
    return {"cpu": cpu, "cores": str(os.cpu_count()), "memory": memory, "os": platform.platform(),
            "python": platform.python_version()}


def versions() -> dict[str, str]:
    names = ("hmpc", "casadi", "numpy", "scipy", "gymnasium", "highway-env", "pyarrow", "matplotlib", "ray")
    out = {n: _version(n) for n in names}
    try:
        head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                              check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, check=True).stdout.strip()
        out["git"] = head + (" (uncommitted changes)" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        out["git"] = "not a git checkout"
    return out


def load() -> str:
    try:
        return " / ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "?"


def run(bench: Benchmark, out: Path, quick: bool) -> Outcome:
    script = HERE / f"{bench.name}.py"
    cmd = [sys.executable, str(script.relative_to(ROOT)), *(bench.quick if quick else bench.args),
           bench.json_flag, str(out / bench.output.format(name=bench.name))]
    plot = out / f"{bench.name}.png" if bench.plot else None
    if plot is not None:
        cmd += ["--plot", str(plot)]
    if not script.is_file():
        return Outcome(bench, cmd, 0.0, None, "", "", f"not run: benchmarks/{script.name} is not in this checkout")
    if quick and not bench.in_quick:
        return Outcome(bench, cmd, 0.0, None, "", "", "not run with --quick (it takes minutes)")
    if bench.needs_env and not os.environ.get(bench.needs_env):
        return Outcome(bench, cmd, 0.0, None, "", "", f"not run: ${bench.needs_env} is not set (the data it runs on)")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p)}
    env.setdefault("MPLBACKEND", "Agg")
    env.setdefault("SDL_VIDEODRIVER", "dummy")
    print(f"benchmarks: {bench.name} ...", file=sys.stderr, flush=True)
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(cmd, check=False, cwd=ROOT, env=env, capture_output=True, text=True,
                              timeout=bench.timeout_s)
    except subprocess.TimeoutExpired as exc:
        text = exc.stdout.decode(errors="replace") if isinstance(exc.stdout, bytes) else exc.stdout or ""
        return Outcome(bench, cmd, time.perf_counter() - t0, None, text, "",
                       f"not finished: stopped after {bench.timeout_s:.0f} s")
    seconds = time.perf_counter() - t0
    note = "" if proc.returncode == 0 else f"failed (exit {proc.returncode})"
    return Outcome(bench, cmd, seconds, proc.returncode, proc.stdout, proc.stderr, note,
                   plot if plot is not None and plot.is_file() else None)


def _table(text: str) -> str:
    """A script's printed output: its Markdown table lines as they are, the rest as a text block."""
    lines = text.rstrip().splitlines()
    out, block = [], []
    for line in lines:
        if line.startswith("|"):
            if block:
                out += ["```text", *block, "```"]
                block = []
            out.append(line)
        else:
            if out and out[-1].startswith("|"):
                out.append("")
            block.append(line)
    if block:
        out += ["```text", *block, "```"]
    return "\n".join(out)


def _shell(cmd: list[str]) -> str:
    return shlex.join(["python", *cmd[1:]])


def write_report(outcomes: list[Outcome], out: Path, header: dict) -> Path:
    lines = ["# hmpc benchmark report", ""]
    lines += [f"- date: {header['date']}", f"- command: `{header['command']}`" + (" (quick: not numbers to quote)" if header["quick"] else ""),
              f"- load average (1 / 5 / 15 min) before: {header['load_before']}, after: {header['load_after']}",
              f"- total: {header['total_s']:.0f} s", ""]
    lines += ["## Machine", "", "| | |", "|---|---|", *(f"| {k} | {v} |" for k, v in header["machine"].items()), ""]
    lines += ["## Versions", "", "| | |", "|---|---|", *(f"| {k} | {v} |" for k, v in header["versions"].items()), ""]
    lines += ["## Summary", "", "| benchmark | status | seconds | command |", "|---|---|---|---|"]
    for o in outcomes:
        status = o.note or "ok"
        lines.append(f"| [{o.bench.name}](#{o.bench.name.replace('_', '-')}) | {status} | {o.seconds:.0f} | "
                     f"`{_shell(o.command)}` |")
    lines.append("")
    for o in outcomes:
        lines += [f"## {o.bench.name.replace('_', '-')}", "", o.bench.what + ".", "", f"`{_shell(o.command)}`", ""]
        if o.note:
            lines += [f"**{o.note}**", ""]
        if o.stdout.strip():
            lines += [_table(o.stdout), ""]
        if o.returncode not in (0, None) or (o.returncode is None and o.stderr):
            tail = "\n".join(o.stderr.strip().splitlines()[-15:])
            lines += ["stderr (last lines):", "", "```text", tail, "```", ""]
        if o.plot is not None:
            lines += [f"![{o.bench.name}]({o.plot.name})", ""]
    path = out / "report.md"
    path.write_text("\n".join(lines))
    return path


def main(argv: list[str] | None = None) -> int:
    names = [b.name for b in BENCHMARKS]
    ap = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=Path("out/bench"), help="folder of report.md, JSON and PNG (default out/bench)")
    ap.add_argument("--quick", action="store_true", help="a short run of each benchmark (a smoke test)")
    ap.add_argument("--only", nargs="+", choices=names, metavar="NAME", help=f"these benchmarks only ({', '.join(names)})")
    args = ap.parse_args(argv)
    out = args.out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    chosen = [b for b in BENCHMARKS if not args.only or b.name in args.only]
    date = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    before, t0 = load(), time.perf_counter()
    outcomes = [run(b, out, args.quick) for b in chosen]
    header = {"date": date, "command": shlex.join(["python", "-m", "benchmarks", *(argv if argv is not None else sys.argv[1:])]),
              "quick": args.quick, "load_before": before, "load_after": load(), "total_s": time.perf_counter() - t0,
              "machine": machine(), "versions": versions()}
    path = write_report(outcomes, out, header)
    print(path)
    return 0 if all(o.returncode in (0, None) for o in outcomes) else 1
