"""``fleetsight-coppeliasim --config bridge.yaml``: move CoppeliaSim scene objects with FleetSight's
tracks (see clients/coppeliasim/README.md)."""

from __future__ import annotations

import argparse
import asyncio
import logging
import sys

from pydantic import ValidationError

from fleetsight_coppeliasim.bridge import BridgeError, CoppeliaSimBridge
from fleetsight_coppeliasim.settings import load_settings


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--config", required=True, help="YAML or JSON bridge config")
    parser.add_argument("--count", type=int, default=None, help="stop after N track sets")
    arguments = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(message)s")
    try:
        settings = load_settings(arguments.config)
    except (OSError, ValueError, ValidationError) as error:
        print(f"fleetsight-coppeliasim: bad config {arguments.config}: {error}", file=sys.stderr)
        return 2
    bridge = CoppeliaSimBridge(settings)
    try:
        asyncio.run(bridge.run(arguments.count))
    except BridgeError as error:
        print(f"fleetsight-coppeliasim: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    finally:
        bridge.close()
    print(dict(bridge.counts))
    return 0


if __name__ == "__main__":
    sys.exit(main())
