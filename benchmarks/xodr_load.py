"""Load time of each OpenDRIVE sample map, its conversion to a LaneNetwork, and carla's agreement.

For every ``*.xodr`` in the maps folder: the median wall time of ``load_xodr`` over
``--repeat`` runs, the time of one ``to_network()``, and (when the ``carla`` wheel is
installed) the lane-centre error against ``carla.Map`` at 1 m waypoints (p99 and max, cm).
Prints a table and writes JSON. Run:
``python benchmarks/xodr_load.py [--maps DIR] [--repeat N] [--json PATH]``.
"""
from __future__ import annotations

import argparse
import importlib.util
import json
import statistics
import time
from pathlib import Path

from hmpc_env.road.opendrive import load_xodr
from hmpc_env.road.opendrive.samples import map_folders


def default_maps_dir() -> Path:
    """$HMPC_MAPS_DIR, else the maps shipped with hmpc (not Town01: pass --maps for it)."""
    for folder in map_folders():
        if folder.is_dir():
            return folder
    raise SystemExit("no maps folder: pass --maps or set HMPC_MAPS_DIR")


def measure(path: Path, repeat: int, with_carla: bool) -> dict:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        m = load_xodr(path)
        times.append(time.perf_counter() - t0)
    t0 = time.perf_counter()
    net = m.to_network()
    row = {"map": path.name, "bytes": path.stat().st_size, "roads": len(m.roads),
           "load_s": statistics.median(times), "to_network_s": time.perf_counter() - t0,
           "lanes": len(net.lane_indices)}
    if with_carla:
        from hmpc_env.road.opendrive.carla_oracle import compare_with_carla

        c = compare_with_carla(path)
        row.update(carla_waypoints=c.waypoints, carla_p99_cm=100 * c.centre_p99_m, carla_max_cm=100 * c.centre_max_m,
                   carla_width_max_m=c.width_max_m, carla_flag_mismatches=c.change_mismatches_standard)
    return row


def main(argv=None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--maps", type=Path, default=None)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--json", default="out/xodr_load.json")
    args = ap.parse_args(argv)
    with_carla = importlib.util.find_spec("carla") is not None
    maps = sorted((args.maps or default_maps_dir()).glob("*.xodr"))
    rows = [measure(p, args.repeat, with_carla) for p in maps]
    head = f"{'map':34s} {'kB':>6s} {'roads':>5s} {'load ms':>8s} {'net ms':>7s} {'lanes':>5s}"
    print(head + (f" {'carla p99 cm':>12s} {'max cm':>7s}" if with_carla else ""))
    for r in rows:
        line = (f"{r['map']:34s} {r['bytes'] / 1e3:6.0f} {r['roads']:5d} {1e3 * r['load_s']:8.1f} "
                f"{1e3 * r['to_network_s']:7.1f} {r['lanes']:5d}")
        if with_carla:
            line += f" {r['carla_p99_cm']:12.4f} {r['carla_max_cm']:7.4f}"
        print(line)
    out = Path(args.json)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"repeat": args.repeat, "carla": with_carla, "maps": rows}, indent=2))
    print(f"wrote {out}")
    return rows


if __name__ == "__main__":
    main()
