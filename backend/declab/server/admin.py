"""Admin commands: ``python -m declab.server.admin create-key USER [--data DIR]``.

Commands work on the lab's database directly (the server may be running):

* ``create-key USER``: make an API key for USER and print it (shown once).
* ``list-keys``: key ids, users, creation and revocation times.
* ``revoke-key KEY_ID``: revoke a key.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from declab.server.auth import ApiKeys
from declab.server.settings import Settings
from declab.store.sqlite import Database

__all__ = ["main"]


def _keys(data: str | None) -> ApiKeys:
    settings = Settings(data_root=Path(data)) if data else Settings()
    settings.data_root.mkdir(parents=True, exist_ok=True)
    keys = ApiKeys(Database(settings.db_path))
    keys.create_schema()
    return keys


def main(argv: Sequence[str] | None = None) -> int:
    """Run one admin command; returns the exit status."""
    parser = argparse.ArgumentParser(prog="python -m declab.server.admin", description=__doc__)
    parser.add_argument("--data", help="data root (default: DECLAB_DATA_ROOT or storage/)")
    commands = parser.add_subparsers(dest="command", required=True)
    create = commands.add_parser("create-key", help="make an API key for a user")
    create.add_argument("user")
    commands.add_parser("list-keys", help="list API keys")
    revoke = commands.add_parser("revoke-key", help="revoke an API key")
    revoke.add_argument("key_id")
    args = parser.parse_args(argv)

    keys = _keys(args.data)
    if args.command == "create-key":
        try:
            token = keys.create(args.user)
        except ValueError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        print(token)
        return 0
    if args.command == "list-keys":
        for key in keys.list_keys():
            created = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(key.created_at))
            state = "revoked" if key.revoked_at else "active"
            print(f"{key.key_id}\t{key.user}\t{created}\t{state}")
        return 0
    if keys.revoke(args.key_id):
        print(f"revoked {args.key_id}")
        return 0
    print(f"error: no active key {args.key_id!r}", file=sys.stderr)
    return 1


if __name__ == "__main__":
    sys.exit(main())
