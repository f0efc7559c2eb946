"""The line `fleetsight up` prints: where the gateway is and, with tokens set, how to open it."""

from fleetsight.settings import FleetSightSettings
from fleetsight.supervisor.commands import gateway_banner


def test_plain_demo_banner_suggests_a_curl():
    banner = gateway_banner(FleetSightSettings(), demo=True)
    assert "at http://127.0.0.1:8000 " in banner
    assert "curl http://127.0.0.1:8000/v1/tracks" in banner


def test_tls_and_tokens_say_https_and_how_to_log_in_without_printing_a_token():
    settings = FleetSightSettings(
        gateway={
            "read_tokens": ["reader-secret"],
            "ssl_certfile": "cert.pem",
            "ssl_keyfile": "key.pem",
        }
    )
    banner = gateway_banner(settings, demo=True)
    assert "at https://127.0.0.1:8000 " in banner
    assert "open https://127.0.0.1:8000/?token=<a read token>" in banner
    assert "reader-secret" not in banner
    assert "curl" not in banner  # a bare curl would get 401
