"""Scenario files: one YAML per scenario, loaded by :mod:`hmpc_env.config`."""
from pathlib import Path

DIRECTORY = Path(__file__).resolve().parent


def scenario_path(name: str) -> Path:
    """Path of a scenario given its name (``left-turn``) or a path to a YAML file."""
    candidate = Path(name)
    if candidate.suffix in (".yaml", ".yml"):
        return candidate
    return DIRECTORY / f"{name}.yaml"


def scenario_names() -> list[str]:
    return sorted(p.stem for p in DIRECTORY.glob("*.yaml"))
