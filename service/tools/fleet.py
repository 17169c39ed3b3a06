"""``fusewatch fleet``: the fleet's server, beside the fleet's router (deploy/fusewatch-fleet.service).

    fusewatch fleet --config /etc/fusewatch/fleet.toml --connect tcp/ROUTER:7446
    fusewatch fleet --config fleet.toml --export sightings.csv --since -3600

It follows every robot on the router, merges the people they see into one view of the fleet
(``fusewatch/fleet/people``, ``q/people``), keeps the sightings in its database
(``q/history?since=…;until=…;robot=…;near=x,y,r;limit=…``) and says who enters and leaves each
zone (``fusewatch/fleet/events``).
"""

from __future__ import annotations

import argparse
import csv
import sqlite3
from typing import TYPE_CHECKING, Any

from service.arguments import add_bus_args, config_from_args
from service.errors import ConfigError

if TYPE_CHECKING:
    from service.fleet.history import History


COLUMNS = ["time_s", "robot", "track_id", "fleet_id", "x_m", "y_m", "vx_mps", "vy_mps", "temperature_c"]


def _known(col: Any) -> list[float | None]:
    """A column with NaN where unknown, as values and None (an empty CSV cell, a Parquet null)."""
    return [None if v != v else v for v in col.tolist()]


def export(history: History, args: argparse.Namespace) -> int:
    """The stored sightings asked for, as CSV, or as Parquet (pyarrow) when the file says so."""
    from service.fleet.history import MAX_LIMIT, parse_query

    given = (("since", args.since), ("until", args.until), ("robot", args.robot_filter), ("limit", str(MAX_LIMIT)))
    q = parse_query(";".join(f"{k}={v}" for k, v in given if v))
    h = history.sightings(q)
    columns = {"time_s": (h.stamp_ns / 1e9).tolist(), "robot": [h.robots[i] for i in h.robot.tolist()],
               "track_id": h.id.tolist(), "fleet_id": h.fleet_id.tolist(), "x_m": h.position_m[:, 0].tolist(),
               "y_m": h.position_m[:, 1].tolist(), "vx_mps": _known(h.velocity_mps[:, 0]),
               "vy_mps": _known(h.velocity_mps[:, 1]), "temperature_c": _known(h.temperature_c)}
    rows = [list(r) for r in zip(*(columns[c] for c in COLUMNS))]
    if args.export.endswith(".parquet"):
        try:
            import pyarrow as pa
            import pyarrow.parquet as pq
        except ImportError:
            raise ConfigError([f"--export {args.export}: Parquet needs pyarrow: pip install 'fusewatch[fleet]'"]) from None
        pq.write_table(pa.table({c: [row[i] for row in rows] for i, c in enumerate(COLUMNS)}), args.export)
    else:
        with open(args.export, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(COLUMNS)
            w.writerows([f"{row[0]:.3f}", *row[1:]] for row in rows)
    print(f"wrote {len(rows)} sightings to {args.export}" + (" (more matched: narrow --since/--until)" if h.truncated else ""))
    return 0


def cmd_fleet(args: argparse.Namespace) -> int:
    from service.fleet.history import open_history
    from service.fleet.step import FleetStep
    from service.runtime.process import Process
    from service.runtime.runner import run_step

    cfg = config_from_args(args)
    fs = cfg.fleet
    database = args.database or fs.database
    where = f"{args.config}: fleet.database" if args.config and not args.database else "--database"
    try:
        history = open_history(database, fs.memory_rows)
    except ImportError:
        raise ConfigError([f"{where}: PostgreSQL needs psycopg: pip install 'fusewatch[fleet]'"]) from None
    except (OSError, ValueError, sqlite3.Error) as exc:
        raise ConfigError([f"{where}: {database}: cannot open it: {exc}"]) from None
    except Exception as exc:  # the PostgreSQL driver's errors (psycopg, an extra)
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ConfigError([f"{where}: cannot connect: {first}"]) from None
    if args.export:
        return export(history, args)
    fleet_cfg = cfg.model_copy(update={"robot": fs.name})  # it publishes under fusewatch/<fleet>/
    with Process("fleet", fleet_cfg, args.connect, service=True) as process:
        print(f"fusewatch fleet: following fusewatch/{fs.robots}/… into {history.where()}, publishing "
              f"fusewatch/{fs.name}/people",
              flush=True)
        run_step(process, FleetStep(fs, history))
    return 0


def add_command(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("fleet", help="the fleet's server: every robot's people in one map, kept in a database")
    add_bus_args(p)
    p.add_argument("--database", help="an SQLite file or postgresql://… (default: fleet.database)")
    p.add_argument("--export", metavar="FILE.csv|FILE.parquet",
                   help="write the stored sightings as CSV (or Parquet: FILE.parquet) and exit")
    p.add_argument("--since", help="with --export: ns since the epoch, seconds before now (-86400, -10s) or ISO 8601",
                   default="-86400")
    p.add_argument("--until", help="with --export: as --since (default: now)")
    p.add_argument("--robot-filter", metavar="NAME", help="with --export: one robot's sightings")
    p.set_defaults(func=cmd_fleet)

