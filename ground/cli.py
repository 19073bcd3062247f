"""`ground`: a fleet's data in a database, and a live dashboard (`serve`); a table out of it (`export`)."""

from __future__ import annotations

import argparse
import asyncio
import logging
import sys
from pathlib import Path

from ground.db.database import EXPORT_TABLES, DatabaseError, open_database
from ground.db.url import DEFAULT_SQLITE, DatabaseUrl, DatabaseUrlError
from ground.export import FORMATS, export
from ground.ingest import DEFAULT_CLIENT_ID

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_USAGE = 2
LOG = logging.getLogger("ground")


class UsageError(ValueError):
    """A bad option; the message names it and what is wrong."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        raise UsageError(message)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="ground", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    s = sub.add_parser("serve", help="store every UAV's topics in the database and serve the dashboard")
    s.add_argument("--mqtt", required=True, metavar="URL", help="the ground broker, mqtt://HOST:PORT")
    s.add_argument("--db", default=DEFAULT_SQLITE, metavar="URL",
                   help=f"sqlite:///FILE or postgresql://USER@HOST:PORT/DB (default {DEFAULT_SQLITE})")
    s.add_argument("--http", default="127.0.0.1:8080", metavar="HOST:PORT",
                   help="where the dashboard listens (default 127.0.0.1:8080; port 0: any free one)")
    s.add_argument("--scenario", default="paper",
                   help="the world assumed for a UAV that announced no plan (default paper)")
    s.add_argument("--client-id", default=DEFAULT_CLIENT_ID,
                   help=f"MQTT client id of the persistent session (default {DEFAULT_CLIENT_ID})")
    s.add_argument("--share", metavar="GROUP",
                   help="split the messages with the other ground processes of GROUP ($share/GROUP/...)")
    s.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    e = sub.add_parser("export", help="write a table of the ground database as CSV or Parquet")
    e.add_argument("--db", default=DEFAULT_SQLITE, metavar="URL", help="the ground database")
    e.add_argument("--format", required=True, choices=FORMATS)
    e.add_argument("--out", required=True, type=Path, metavar="FILE")
    e.add_argument("--table", default="packet", choices=EXPORT_TABLES, help="(default packet)")
    return parser


def main(argv: list[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
    except UsageError as error:
        print(f"ground: error: {error}", file=sys.stderr)
        return EXIT_USAGE
    logging.basicConfig(level=logging.DEBUG if getattr(args, "verbose", False) else logging.INFO,
                        stream=sys.stderr, format="ground: %(message)s")
    if args.command == "serve":
        return _serve(args)
    return _export(args)


def _http_address(text: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or int(port) > 65535:
        raise UsageError(f"--http {text!r}: expected HOST:PORT (port 0-65535)")
    return host.strip("[]"), int(port)


def _serve(args: argparse.Namespace) -> int:
    from ground.broker import BrokerAddress, BrokerUrlError
    from ground.messages import NAME_PATTERN
    from ground.plan import Plan
    from ground.service import ServeConfig, listen, serve
    from policies.world.scenario import ScenarioError, load

    try:
        broker = BrokerAddress.parse(args.mqtt)
        database = DatabaseUrl.parse(args.db)
        host, port = _http_address(args.http)
        plan = Plan.of(load(args.scenario))
        for option, value in (("--client-id", args.client_id), ("--share", args.share)):
            if value is not None and not NAME_PATTERN.fullmatch(value):
                raise UsageError(f"{option} {value!r}: use letters, digits and _ . : - (at most 64)")
    except (BrokerUrlError, DatabaseUrlError, ScenarioError, UsageError) as error:
        print(f"ground: error: {error}", file=sys.stderr)
        return EXIT_USAGE
    try:
        sock = listen(host, port)
    except OSError as error:
        print(f"ground: error: --http {args.http}: cannot listen ({error.strerror or error})",
              file=sys.stderr)
        return EXIT_USAGE
    try:
        writer = open_database(database)
        applied = writer.migrate()
    except DatabaseError as error:
        sock.close()
        print(f"ground: error: {error}", file=sys.stderr)
        return EXIT_USAGE if "newer than" in str(error) else EXIT_FAILED
    if applied:
        LOG.info("database %s: migrations %s applied", database.redacted, applied)
    bound = sock.getsockname()
    url = f"http://{host if ':' not in host else f'[{host}]'}:{bound[1]}/"
    print(f"ground: dashboard at {url} (MQTT {broker.url}, database {database.redacted})", flush=True)
    asyncio.run(serve(ServeConfig(broker, database, host, bound[1], plan, args.client_id, args.share),
                      writer, sock))
    return EXIT_OK


def _export(args: argparse.Namespace) -> int:
    try:
        if not args.out.parent.is_dir():
            raise UsageError(f"--out {str(args.out)!r}: no directory {str(args.out.parent)!r}")
        database = DatabaseUrl.parse(args.db)
        if database.path is not None and not database.path.exists():
            raise DatabaseUrlError(f"--db {args.db!r}: no such file {str(database.path)!r}")
    except (DatabaseUrlError, UsageError) as error:
        print(f"ground: error: {error}", file=sys.stderr)
        return EXIT_USAGE
    try:
        with open_database(database) as db:
            db.check_schema()
            rows = export(db, args.table, args.format, args.out)
    except DatabaseError as error:
        print(f"ground: error: {error}", file=sys.stderr)
        return EXIT_USAGE
    print(f"ground: {rows} rows of {args.table} written to {args.out}")
    return EXIT_OK
