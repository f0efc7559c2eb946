"""Zenoh security settings: what they write into Zenoh's config, what they refuse, and the
warning for a router open beyond loopback to anyone."""

import json

import pytest
import yaml
from pydantic import ValidationError
from support import REPO

from fleetsight.common.errors import ConfigError
from fleetsight.common.settings import ZenohSettings, load_settings
from fleetsight.common.zenoh_session import exposure_warning, zenoh_config, zenoh_entries
from fleetsight.settings import FleetSightSettings


def test_tls_auth_and_acl_land_on_zenoh_s_own_config_paths(tmp_path):
    secret = tmp_path / "pw"
    secret.write_text("s3cret\n")
    settings = ZenohSettings.model_validate(
        {
            "connect": ["tls/127.0.0.1:7447"],
            "tls": {
                "root_ca_certificate": "ca.pem",
                "certificate": "c.pem",
                "private_key": "c.key",
                "mtls": True,
            },
            "auth": {"user": "camera", "password_file": str(secret)},
            "access_control": {
                "enabled": True,
                "rules": [
                    {
                        "id": "r",
                        "messages": ["put"],
                        "permission": "allow",
                        "key_exprs": ["fleetsight/*/frame"],
                    }
                ],
                "subjects": [{"id": "s", "usernames": ["camera"]}],
                "policies": [{"id": "p", "rules": ["r"], "subjects": ["s"]}],
            },
        }
    )
    config = zenoh_config(settings)  # Zenoh accepts every entry
    tls = json.loads(config.get_json("transport/link/tls"))
    assert tls["root_ca_certificate"] == "ca.pem" and tls["enable_mtls"] is True
    assert tls["connect_certificate"] == "c.pem" and tls["connect_private_key"] == "c.key"
    usrpwd = json.loads(config.get_json("transport/auth/usrpwd"))
    assert usrpwd["user"] == "camera" and usrpwd["password"] == "s3cret"
    acl = json.loads(config.get_json("access_control"))
    assert acl["enabled"] is True and acl["policies"][0]["subjects"] == ["s"]
    assert acl["rules"][0]["flows"] == ["ingress", "egress"]


def test_defaults_leave_zenoh_s_security_untouched():
    entries = zenoh_entries(ZenohSettings())
    assert set(entries) == {
        "mode",
        "connect/endpoints",
        "listen/endpoints",
        "scouting/multicast/enabled",
    }


@pytest.mark.parametrize(
    ("auth", "reason"),
    [
        ({"user": "camera"}, "needs a password"),
        ({"password": "x"}, "needs a user"),
        ({"user": "a", "password": "x", "password_file": "f"}, "not both"),
    ],
)
def test_credentials_that_cannot_work_are_refused(auth, reason):
    with pytest.raises(ValidationError, match=reason):
        ZenohSettings.model_validate({"auth": auth})


def test_a_policy_naming_an_unknown_rule_is_refused():
    with pytest.raises(ValidationError, match="unknown ids: nope"):
        ZenohSettings.model_validate(
            {
                "access_control": {
                    "subjects": [{"id": "s"}],
                    "policies": [{"id": "p", "rules": ["nope"], "subjects": ["s"]}],
                }
            }
        )


def test_unreadable_password_file_is_a_config_error(tmp_path):
    settings = ZenohSettings.model_validate(
        {"auth": {"user": "u", "password_file": str(tmp_path / "missing")}}
    )
    with pytest.raises(ConfigError, match="cannot read zenoh auth password_file"):
        zenoh_config(settings)


def test_the_password_never_shows_in_dumps():
    settings = ZenohSettings.model_validate({"auth": {"user": "u", "password": "s3cret"}})
    assert "s3cret" not in repr(settings) and "s3cret" not in settings.model_dump_json()


def test_each_service_gets_its_own_identity_from_one_config():
    settings = ZenohSettings.model_validate(
        {
            "auth": {"user": "{service}", "password_file": "certs/{service}.password"},
            "tls": {"certificate": "certs/{service}.pem", "private_key": "certs/{service}.key"},
        }
    )
    detector = settings.for_service("detector")
    assert detector.auth.user == "detector"
    assert detector.auth.password_file == "certs/detector.password"
    assert detector.tls.certificate == "certs/detector.pem"
    assert settings.auth.user == "{service}"  # the original is unchanged


@pytest.mark.parametrize(
    ("listen", "auth", "tls", "warned"),
    [
        (["tcp/127.0.0.1:7447"], {}, {}, False),
        (["tcp/[::1]:7447", "tcp/localhost:7447"], {}, {}, False),
        (["tcp/0.0.0.0:7447"], {}, {}, True),
        (["tls/192.168.1.5:7447#iface=wlan0"], {}, {"certificate": "c", "private_key": "k"}, True),
        (["tcp/0.0.0.0:7447"], {"dictionary_file": "users.txt"}, {}, False),
        (["tls/0.0.0.0:7447"], {}, {"mtls": True}, False),
    ],
)
def test_router_open_beyond_loopback_to_anyone_is_warned_of(listen, auth, tls, warned):
    settings = ZenohSettings.model_validate(
        {"mode": "router", "listen": listen, "connect": [], "auth": auth, "tls": tls}
    )
    warning = exposure_warning(settings)
    assert (warning is not None) == warned
    if warned:
        assert "INSECURE" in warning and "Secure deployment" in warning


def test_config_check_names_the_exposure(tmp_path, capsys):
    from fleetsight.supervisor.config_check import check_config

    path = tmp_path / "open.yaml"
    path.write_text(yaml.safe_dump({"router": {"listen": ["tcp/0.0.0.0:7447"]}}))
    assert "INSECURE" in check_config(str(path))
    assert "INSECURE" not in check_config(str(REPO / "deploy/fleetsight.yaml"))


def test_the_secure_example_loads_and_gives_every_service_credentials():
    settings = load_settings(FleetSightSettings, REPO / "deploy/fleetsight-secure.yaml")
    assert settings.router.access_control.enabled
    assert settings.router.auth.dictionary_file
    users = {s.usernames[0] for s in settings.router.access_control.subjects}
    assert set(settings.supervisor.services) <= users and "robot" in users
    assert exposure_warning(settings.router.zenoh_settings(settings.zenoh)) is None
