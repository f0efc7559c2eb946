"""Print every confirmed track's position as it streams, reconnecting through gateway restarts.

pip install ./clients/python
python clients/python/examples/follow_tracks.py [--url http://127.0.0.1:8000] [--token T]
                                                [--camera cam0] [--count N] [--units mm]
"""

from __future__ import annotations

import argparse
import asyncio
import sys

from fleetsight_client import AsyncFleetSightClient, Convention


async def follow(url: str, token: str | None, camera: str | None, count: int, units: str) -> int:
    convention = Convention(units="mm") if units == "mm" else Convention()
    async with AsyncFleetSightClient(url, token=token, convention=convention) as client:
        health = await client.health()
        print(f"gateway {url}: {health.status}", *health.reasons, sep="\n  ")
        received = 0
        async with client.stream_tracks(camera=camera, max_rate_hz=10) as stream:
            async for message in stream:
                tracks = message.data
                where = ", ".join(
                    f"#{t.track_id} {t.class_name} "
                    + " ".join(f"{v:+.3f}" for v in t.pose.translation)
                    for t in tracks.tracks
                    if t.pose is not None and t.state == "confirmed"
                )
                print(
                    f"{tracks.camera_id} #{tracks.seq} ({tracks.frame_id}, "
                    f"{tracks.age_ms():.0f} ms old, {message.dropped} dropped): {where}"
                )
                received += 1
                if count and received >= count:
                    break
        print(f"{received} messages, {stream.reconnects} reconnects")
    return 0


def main() -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--url", default="http://127.0.0.1:8000")
    parser.add_argument("--token", default=None, help="bearer token, where the gateway sets them")
    parser.add_argument("--camera", default=None)
    parser.add_argument("--count", type=int, default=0, help="stop after N messages (0: never)")
    parser.add_argument("--units", choices=("m", "mm"), default="m")
    arguments = parser.parse_args()
    coroutine = follow(
        arguments.url, arguments.token, arguments.camera, arguments.count, arguments.units
    )
    return asyncio.run(coroutine)


if __name__ == "__main__":
    sys.exit(main())
