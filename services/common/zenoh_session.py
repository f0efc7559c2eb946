"""The one helper that turns ZenohSettings into a Zenoh session.

A process opens one session for its whole life (the architecture's rule); tests may open several.
Security is Zenoh's own (no broker of ours): TLS and mutual TLS on ``tls/`` endpoints, user/password
authentication, and the access-control rules a router enforces. The settings name them; this
module writes them at the config paths of eclipse-zenoh 1.10 (transport.link.tls,
transport.auth.usrpwd, access_control).
"""

from __future__ import annotations

import ipaddress
import json
from pathlib import Path
from typing import Any

import zenoh

from .errors import ConfigError, TransportError
from .settings import TlsSettings, UserPasswordSettings, ZenohSettings

_TLS = "transport/link/tls"
_USRPWD = "transport/auth/usrpwd"


def zenoh_entries(settings: ZenohSettings) -> dict[str, object]:
    """Config path -> value for these settings, extra_config last (it wins); what zenoh_config
    inserts and what `fleetsight config zenoh-router` prints."""
    entries: dict[str, object] = {
        "mode": settings.mode,
        "connect/endpoints": settings.connect,
        "listen/endpoints": settings.listen,
        "scouting/multicast/enabled": settings.multicast_scouting,
    }
    entries.update(_tls_entries(settings.tls))
    entries.update(_auth_entries(settings.auth))
    if settings.access_control.enabled:
        entries["access_control"] = settings.access_control.model_dump(exclude_none=True)
    entries.update(settings.extra_config)
    return entries


def _tls_entries(tls: TlsSettings) -> dict[str, object]:
    if not tls.enabled:
        return {}
    entries: dict[str, object] = {
        f"{_TLS}/enable_mtls": tls.mtls,
        f"{_TLS}/verify_name_on_connect": tls.verify_name_on_connect,
    }
    if tls.root_ca_certificate:
        entries[f"{_TLS}/root_ca_certificate"] = tls.root_ca_certificate
    # One certificate serves both roles: a router listens with it, and it is what a client (or a
    # router dialling a peer router) shows under mTLS.
    for role in ("listen", "connect"):
        if tls.certificate:
            entries[f"{_TLS}/{role}_certificate"] = tls.certificate
        if tls.private_key:
            entries[f"{_TLS}/{role}_private_key"] = tls.private_key
    return entries


def _auth_entries(auth: UserPasswordSettings) -> dict[str, object]:
    entries: dict[str, object] = {}
    if auth.user:
        entries[f"{_USRPWD}/user"] = auth.user
        entries[f"{_USRPWD}/password"] = _password(auth)
    if auth.dictionary_file:  # read by Zenoh when the router opens (`config check` finds it)
        entries[f"{_USRPWD}/dictionary_file"] = auth.dictionary_file
    return entries


def _password(auth: UserPasswordSettings) -> str:
    if auth.password is not None:
        return auth.password.get_secret_value()
    assert auth.password_file is not None  # the model's validator requires one of the two
    try:
        lines = Path(auth.password_file).read_text(encoding="utf-8").splitlines()
    except OSError as error:
        raise ConfigError(
            f"cannot read zenoh auth password_file {auth.password_file}: {error.strerror or error}"
        ) from error
    if not lines or not lines[0]:
        raise ConfigError(f"zenoh auth password_file {auth.password_file} is empty")
    return lines[0]


def zenoh_config(settings: ZenohSettings) -> zenoh.Config:
    """A zenoh.Config with explicit endpoints, multicast scouting as configured (off by default)
    and the security settings given."""
    config = zenoh.Config()
    for path, value in zenoh_entries(settings).items():
        try:
            config.insert_json5(path, json.dumps(value))
        except zenoh.ZError as error:
            shown = "<secret>" if path.endswith("/password") else repr(value)
            raise TransportError(f"invalid Zenoh config entry {path}={shown}: {error}") from error
    return config


def open_session(settings: ZenohSettings) -> zenoh.Session:
    """Open the session; TransportError says which endpoints could not be reached."""
    try:
        return zenoh.open(zenoh_config(settings))
    except zenoh.ZError as error:
        where = settings.connect if settings.mode == "client" else settings.listen
        hint = ""
        if any(e.startswith("tls/") for e in where) and not settings.tls.root_ca_certificate:
            hint = " (a tls/ endpoint needs zenoh.tls.root_ca_certificate)"
        raise TransportError(
            f"cannot open a Zenoh {settings.mode} session (endpoints {where}): {error}{hint}"
        ) from error


def exposure_warning(settings: ZenohSettings) -> str | None:
    """A warning when this session listens beyond loopback and lets anyone in: no user/password
    dictionary and no mutual TLS. None when it is closed to strangers (or listens on loopback)."""
    exposed = [e for e in settings.listen if not _is_loopback(e)]
    if not exposed or settings.auth.dictionary_file or settings.tls.mtls:
        return None
    return (
        f"INSECURE: the Zenoh {settings.mode} listens on {', '.join(exposed)} beyond loopback "
        "with no authentication (no auth.dictionary_file, no tls.mtls): anyone who reaches it "
        "can publish frames and read every stream; see README, 'Secure deployment'"
    )


def _is_loopback(endpoint: str) -> bool:
    """Whether a ``proto/host:port`` endpoint only accepts this machine (unix sockets do)."""
    protocol, _, address = endpoint.partition("/")
    if protocol in ("unixsock-stream", "unixpipe", "vsock"):
        return True
    host = address.split("#", 1)[0].split("?", 1)[0].rpartition(":")[0].strip("[]")
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False  # a host name other than localhost may resolve to anything


def router_config_document(settings: ZenohSettings) -> str:
    """These settings as a Zenoh config file (JSON, which is JSON5): the nested form of
    zenoh_entries, for a router run from the official image (`zenohd --config`). Secrets stay
    out: a password is written as the path of its file only when given as password_file."""
    document: dict[str, Any] = {}
    for path, value in zenoh_entries(settings).items():
        *parents, leaf = path.split("/")
        node = document
        for parent in parents:
            node = node.setdefault(parent, {})
        node[leaf] = value
    return json.dumps(document, indent=2)
