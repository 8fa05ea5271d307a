"""Running tasks into a store: skip the finished ones (resume), a rich progress bar with ETA,
every row stored as it arrives (flushed in batches), and on Ctrl-C or an error the finished
rows written before the driver stops."""
from __future__ import annotations

import sys


def run_tasks(tasks: list[dict], backend, store, progress: bool = True, label: str = "sweep") -> list[dict]:
    """Run the tasks ``store`` has not finished on ``backend``; the rows of this call, in
    arrival order. Raises KeyboardInterrupt after keeping the finished rows on Ctrl-C."""
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    todo = [t for t in tasks if t["task_id"] not in store.done]
    rows: list[dict] = []
    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TextColumn("episodes"),
               TimeElapsedColumn(), TextColumn("eta"), TimeRemainingColumn())
    with Progress(*columns, disable=not progress, transient=False) as bar:
        done = len(tasks) - len(todo)
        job = bar.add_task(label, total=len(tasks), completed=done)
        try:
            for row in backend.run(todo):
                store.add(row)
                rows.append(row)
                bar.advance(job)
        except KeyboardInterrupt:  # start nothing new; keep what the workers finish (a second Ctrl-C aborts)
            print("hmpc: stopping: waiting for the running episodes (Ctrl-C again to abort them)", file=sys.stderr)
            for row in backend.drain():
                store.add(row)
                rows.append(row)
            raise
        finally:
            store.flush()
    return rows


def interrupted_message(store, total: int) -> None:
    print(f"hmpc: interrupted: {len(store.done)} of {total} episodes are in {store.out}; "
          f"run the same command again to resume", file=sys.stderr)


def run_all(tasks: list[dict], args, store, label: str = "sweep") -> list[dict] | None:
    """A command's whole run: the backend of ``args`` (``--backend``, ``--workers``, ``--address``),
    every task not done, then the stored rows of ``tasks`` (finished earlier or now); None after a
    Ctrl-C, with the finished rows kept and the resume said on stderr."""
    from hmpc_env.sweep.backends import make_backend
    from hmpc_env.sweep.store import read_rows

    backend = make_backend(args.backend, args.workers, args.address)
    try:
        run_tasks(tasks, backend, store, progress=not args.quiet, label=label)
    except KeyboardInterrupt:
        interrupted_message(store, len(tasks))
        return None
    finally:
        backend.close()
    ids = {t["task_id"] for t in tasks}
    return [r for r in read_rows(store.out).to_pylist() if r["task_id"] in ids]
