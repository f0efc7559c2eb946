"""Peer trackers for the benchmarks, behind the harness's BoxTracker interface.

They are optional extras (see docs/tracker.md for the exact installs): importing this package
needs none of them; building one that is not installed raises PeerUnavailable with the command
that installs it.
"""

from .adapters import PEERS, PeerUnavailable, make_peer

__all__ = ["PEERS", "PeerUnavailable", "make_peer"]
