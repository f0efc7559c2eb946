"""Configuration: one YAML or TOML file for the whole system, FLEETSIGHT_* environment overrides.

Every model forbids unknown keys, so a typo is an error that names the key instead of a setting
silently ignored. Environment variables use ``__`` between levels and win over the file, e.g.
``FLEETSIGHT_GATEWAY__PORT=9000`` or ``FLEETSIGHT_ZENOH__CONNECT='["tcp/10.0.0.2:7447"]'``.
"""

from __future__ import annotations

import json
import os
import tomllib
import types
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any, Literal, TypeVar, Union, get_args, get_origin

import pydantic
import yaml
from pydantic import BaseModel, ConfigDict, Discriminator, Field, SecretStr, Tag, model_validator
from pydantic.fields import FieldInfo
from pydantic_settings import (
    BaseSettings,
    PydanticBaseSettingsSource,
    SettingsConfigDict,
    SettingsError,
)

from .errors import ConfigError

ENV_PREFIX = "FLEETSIGHT_"
ENV_NESTED_DELIMITER = "__"
SUPERVISOR_PID_ENV = "FLEETSIGHT_SUPERVISOR_PID"
"""Set by `fleetsight up` in each child's environment: the supervisor's pid."""
SUPERVISOR_REPORT_ENV = "FLEETSIGHT_SUPERVISOR_REPORT"
"""Set by `fleetsight up` in each child's environment: the file where it keeps each child's state
(fleetsight.common.supervision), which the gateway's /v1/health reads."""
# Variables with the prefix that configure the process itself rather than a settings field.
SERVICE_PLACEHOLDER = "{service}"
"""Replaced by the service's name in zenoh.auth.user, .password_file, zenoh.tls.certificate and
.private_key (ZenohSettings.for_service)."""
ONNX_CACHE_ENV = "FLEETSIGHT_ONNX_CACHE"
"""Where the shipped detector weights' ONNX export is cached (fleetsight.detector.onnx_cache)."""
PROCESS_VARIABLES = frozenset(
    {SUPERVISOR_PID_ENV, SUPERVISOR_REPORT_ENV, ONNX_CACHE_ENV, "FLEETSIGHT_LOG_LEVEL"}
)
"""FLEETSIGHT_* variables that configure a process, not a settings field."""
_ENV_NOT_SETTINGS = PROCESS_VARIABLES
CHOICE_ERROR = "unknown_type"
"""The error type of a `type` that names none of a choice's members (see choice_of)."""
# Prefix of the tags choice_of gives its members. Pydantic puts a member's tag in the location of
# every error inside it (`tracker.algorithm.<tag>.gate_metres`); the prefix lets
# describe_validation_error drop it, so the key it prints is the key a user writes.
_TAG_PREFIX = "type="

S = TypeVar("S", bound=BaseSettings)


class StrictModel(BaseModel):
    """Base of every configuration section: unknown keys and NaN are refused."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class FrozenModel(StrictModel):
    """A StrictModel whose instances never change: data shared and cached once loaded (the robot
    registry)."""

    model_config = ConfigDict(frozen=True)


def choice_of(*models: type[BaseModel], default: str) -> Any:
    """A config field holding one of ``models``, chosen by its ``type`` key (``default`` when the
    key is absent, so ``tracker: {algorithm: {n_init: 3}}`` tunes the default algorithm)."""
    tags = [model.model_fields["type"].default for model in models]
    if default not in tags:
        raise ValueError(f"default {default!r} is not one of {tags}")

    def tag_of(value: Any) -> str:
        if isinstance(value, dict):
            return _TAG_PREFIX + str(value.get("type", default))
        return _TAG_PREFIX + str(getattr(value, "type", default))

    members = tuple(
        Annotated[model, Tag(_TAG_PREFIX + tag)] for model, tag in zip(models, tags, strict=True)
    )
    # An unknown `type` gets a message of ours: pydantic's own names the discriminator function.
    discriminator = Discriminator(
        tag_of,
        custom_error_type=CHOICE_ERROR,
        custom_error_message=f"unknown type; the types are {', '.join(tags)}",
        custom_error_context={"types": ", ".join(tags)},
    )
    # A union built at run time: Union[...] over a tuple (the | operator has no tuple form).
    return Annotated[Union[members], discriminator]  # noqa: UP007


AclFlow = Literal["ingress", "egress"]
AclMessage = Literal[
    "put",
    "delete",
    "declare_subscriber",
    "query",
    "reply",
    "declare_queryable",
    "liveliness_token",
    "declare_liveliness_subscriber",
    "liveliness_query",
]


class TlsSettings(StrictModel):
    """TLS on `tls/HOST:PORT` endpoints (Zenoh's transport.link.tls). Paths are PEM files.

    A client needs ``root_ca_certificate`` (the CA that signed the router's certificate); a router
    needs ``certificate`` and ``private_key``. With ``mtls`` both sides present a certificate
    signed by the CA, and the router's access control can name clients by their common name."""

    root_ca_certificate: str | None = Field(
        None, description="PEM file of the CA that signed the other side's certificate"
    )
    certificate: str | None = Field(None, description="PEM file of this side's certificate")
    private_key: str | None = Field(None, description="PEM file of this side's private key")
    mtls: bool = Field(False, description="both sides present certificates (mutual TLS)")
    verify_name_on_connect: bool = Field(
        True, description="a client checks the router's certificate names the host it dialled"
    )

    @property
    def enabled(self) -> bool:
        return any((self.root_ca_certificate, self.certificate, self.private_key, self.mtls))


class UserPasswordSettings(StrictModel):
    """Zenoh's user/password authentication (transport.auth.usrpwd).

    A client (or a router that connects to another router) gives ``user`` and ``password`` (or
    ``password_file``, so the secret stays out of the config: a mounted secret, a file readable by
    the service only). A router checks its clients against ``dictionary_file``: one
    ``user:password`` line each."""

    user: str | None = None
    password: SecretStr | None = Field(
        None, description="prefer password_file or FLEETSIGHT_ZENOH__AUTH__PASSWORD"
    )
    password_file: str | None = Field(None, description="file whose first line is the password")
    dictionary_file: str | None = Field(
        None, description="router: file of user:password lines it accepts"
    )

    @model_validator(mode="after")
    def _one_password(self) -> UserPasswordSettings:
        if self.password is not None and self.password_file is not None:
            raise ValueError("give password or password_file, not both")
        if (self.password is not None or self.password_file is not None) and not self.user:
            raise ValueError("a password needs a user")
        if self.user and self.password is None and self.password_file is None:
            raise ValueError(f"user {self.user!r} needs a password or password_file")
        return self


class AclRule(StrictModel):
    """Which messages on which keys one rule allows or denies (access_control.rules)."""

    id: str
    messages: list[AclMessage] = Field(min_length=1)
    flows: list[AclFlow] = Field(
        default_factory=lambda: list(get_args(AclFlow)),
        description="ingress: messages from the subject; egress: messages to it",
    )
    permission: Literal["allow", "deny"]
    key_exprs: list[str] = Field(min_length=1)


class AclSubject(StrictModel):
    """Who a policy applies to (access_control.subjects); a subject matches a remote when every
    field given matches (an empty subject matches everyone)."""

    id: str
    usernames: list[str] | None = Field(None, description="user/password user names")
    cert_common_names: list[str] | None = Field(None, description="mTLS certificate CNs")
    interfaces: list[str] | None = Field(None, description="network interfaces, e.g. wlan0")
    link_protocols: list[str] | None = Field(None, description="tcp, tls, quic, ...")
    zids: list[str] | None = None


class AclPolicy(StrictModel):
    id: str
    rules: list[str] = Field(min_length=1)
    subjects: list[str] = Field(min_length=1)


class AccessControlSettings(StrictModel):
    """Zenoh's access control (the access_control section): enforced by the router on what each
    remote sends (ingress) and is sent (egress). See deploy/fleetsight-secure.yaml for the
    example policy."""

    enabled: bool = False
    default_permission: Literal["allow", "deny"] = "deny"
    rules: list[AclRule] = Field(default_factory=list)
    subjects: list[AclSubject] = Field(default_factory=list)
    policies: list[AclPolicy] = Field(default_factory=list)

    @model_validator(mode="after")
    def _references_exist(self) -> AccessControlSettings:
        rules = {rule.id for rule in self.rules}
        subjects = {subject.id for subject in self.subjects}
        for policy in self.policies:
            missing = [r for r in policy.rules if r not in rules]
            missing += [s for s in policy.subjects if s not in subjects]
            if missing:
                raise ValueError(f"policy {policy.id!r} names unknown ids: {', '.join(missing)}")
        return self


class ZenohSettings(StrictModel):
    """How this process joins the Zenoh network (one session for the process's whole life)."""

    mode: Literal["client", "peer", "router"] = "client"
    connect: list[str] = Field(
        default_factory=lambda: ["tcp/127.0.0.1:7447"],
        description="endpoints to connect to, e.g. tcp/127.0.0.1:7447 or tls/router:7447",
    )
    listen: list[str] = Field(default_factory=list, description="endpoints to listen on")
    multicast_scouting: bool = Field(
        False, description="discover peers by UDP multicast; off so nothing leaves loopback"
    )
    tls: TlsSettings = Field(default_factory=TlsSettings)
    auth: UserPasswordSettings = Field(default_factory=UserPasswordSettings)
    access_control: AccessControlSettings = Field(
        default_factory=AccessControlSettings,
        description="enforced where this session routes (a router); see RouterSettings",
    )
    extra_config: dict[str, Any] = Field(
        default_factory=dict,
        description="raw Zenoh config entries (JSON5 paths to values) for anything not above",
    )

    def for_service(self, service: str) -> ZenohSettings:
        """These settings with ``{service}`` in the credential paths and user name replaced by
        the service's name: one config gives every service its own identity (user ``{service}``,
        certificate ``certs/{service}.pem``), under `fleetsight up` and in every container."""

        def fill(value: str | None) -> str | None:
            return value.replace(SERVICE_PLACEHOLDER, service) if value else value

        tls = self.tls.model_copy(
            update={
                "certificate": fill(self.tls.certificate),
                "private_key": fill(self.tls.private_key),
            }
        )
        auth = self.auth.model_copy(
            update={"user": fill(self.auth.user), "password_file": fill(self.auth.password_file)}
        )
        return self.model_copy(update={"tls": tls, "auth": auth})


MIB = 1024 * 1024


class IngressByteLimits(StrictModel):
    """The largest sample accepted on each key, in bytes, checked in the Zenoh callback before the
    payload is copied or decoded (Zenoh's own limit is 1 GiB). A larger one is refused as
    ``too_large``."""

    frame: int = Field(
        32 * MIB, ge=1024, description="a frame's pixels: 32 MiB holds a 3840x2160 bgr8 frame"
    )
    frame_header: int = Field(
        64 * 1024, ge=256, description="a frame's FrameHeader attachment (JSON)"
    )
    detections: int = Field(4 * MIB, ge=1024, description="a DetectionSet (JSON)")
    poses: int = Field(4 * MIB, ge=1024, description="a PoseSet (JSON)")
    tracks: int = Field(4 * MIB, ge=1024, description="a TrackSet (JSON)")
    groundtruth: int = Field(4 * MIB, ge=1024, description="a GroundTruthSet (JSON)")
    status: int = Field(256 * 1024, ge=1024, description="a ServiceStatus (JSON)")


class IngressSettings(StrictModel):
    """Bounds on what a service takes in from the network (services/common/ingress.py); every
    refusal is counted under its reason in the service's status."""

    max_bytes: IngressByteLimits = Field(default_factory=IngressByteLimits)
    max_image_width: int = Field(
        7680,
        ge=16,
        le=16384,
        description="widest frame decoded (FrameHeader and, for JPEG, the file's own header, "
        "read before decoding); wider: frame_too_large",
    )
    max_image_height: int = Field(
        4320, ge=16, le=16384, description="tallest frame decoded; taller: frame_too_large"
    )
    max_future_skew_s: float = Field(
        2.0,
        gt=0,
        description="a capture stamp further than this ahead of the receiver's clock is refused "
        "as future_time (hosts' clocks must agree within it)",
    )
    max_cameras: int = Field(
        64,
        ge=1,
        description="cameras a service keeps state for (tracker, pose priors, gateway); a new "
        "camera beyond it, with none idle to evict, is refused as too_many_cameras",
    )
    camera_idle_timeout_s: float = Field(
        300.0,
        gt=0,
        description="a camera silent this long has its state evicted (its tracks are forgotten)",
    )


class RootSettings(BaseSettings):
    """Base of the top-level settings: file values as init data, environment on top."""

    model_config = SettingsConfigDict(
        extra="forbid",
        env_prefix=ENV_PREFIX,
        env_nested_delimiter=ENV_NESTED_DELIMITER,
        nested_model_default_partial_update=True,
        case_sensitive=False,
    )

    @classmethod
    def settings_customise_sources(
        cls,
        settings_cls: type[BaseSettings],
        init_settings: PydanticBaseSettingsSource,
        env_settings: PydanticBaseSettingsSource,
        dotenv_settings: PydanticBaseSettingsSource,
        file_secret_settings: PydanticBaseSettingsSource,
    ) -> tuple[PydanticBaseSettingsSource, ...]:
        # The file's content arrives as init data; the environment overrides it.
        return (env_settings, init_settings)


def read_config_file(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The mapping in a .yaml/.yml/.toml/.json file; ConfigError with the reason otherwise."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as error:
        raise ConfigError(f"cannot read config file {path}: {error.strerror or error}") from error
    try:
        if path.suffix in (".yaml", ".yml"):
            data = yaml.safe_load(text)
        elif path.suffix == ".toml":
            data = tomllib.loads(text)
        elif path.suffix == ".json":
            data = json.loads(text)
        else:
            raise ConfigError(f"config file {path} must end in .yaml, .yml, .toml or .json")
    except (yaml.YAMLError, tomllib.TOMLDecodeError, json.JSONDecodeError) as error:
        raise ConfigError(
            f"config file {path} is not valid {path.suffix[1:].upper()}: {error}"
        ) from error
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"config file {path} must hold a mapping at the top level")
    return data


def load_settings(
    settings_type: type[S],
    path: str | os.PathLike[str] | None = None,
) -> S:
    """Settings from an optional file plus FLEETSIGHT_* variables; ConfigError names bad keys."""
    data = read_config_file(path) if path is not None else {}
    _refuse_unknown_environment(settings_type, os.environ)
    _refuse_non_json_environment(settings_type, os.environ)
    source = f"config file {path} with FLEETSIGHT_* overrides" if path else "configuration"
    try:
        return settings_type(**data)
    except pydantic.ValidationError as error:
        raise ConfigError(describe_validation_error(error, source)) from error
    except SettingsError as error:
        # pydantic-settings could not decode a variable the walk above did not reach (inside a
        # choice): its message names the section, its cause what was wrong.
        raise ConfigError(
            f"cannot read the FLEETSIGHT_* environment: {error} ({error.__cause__})"
        ) from error


def describe_validation_error(error: pydantic.ValidationError, source: str) -> str:
    """One line per problem: the dotted key, what is wrong, and (for typos) the allowed keys."""
    lines = [f"invalid {source}:"]
    for problem in error.errors(include_url=False):
        key = config_key(problem["loc"])
        if problem["type"] == "extra_forbidden":
            lines.append(f"  {key}: unknown key")
        elif problem["type"] == CHOICE_ERROR:
            given = problem.get("input")
            kind = given.get("type") if isinstance(given, dict) else given
            types_ = problem.get("ctx", {}).get("types", "")
            lines.append(f"  {key}.type: unknown type {kind!r}; the types are {types_}")
        else:
            lines.append(f"  {key}: {problem['msg']} (got {problem.get('input')!r})")
    return "\n".join(lines)


def config_key(loc: tuple[int | str, ...]) -> str:
    """An error location as the dotted key a user writes (choice_of's member tags left out)."""
    return ".".join(
        str(part) for part in loc if not (isinstance(part, str) and part.startswith(_TAG_PREFIX))
    )


def _refuse_unknown_environment(
    settings_type: type[BaseSettings], environ: os._Environ[str] | dict[str, str]
) -> None:
    sections = {name.lower() for name in settings_type.model_fields}
    for name in environ:
        upper = name.upper()
        if not upper.startswith(ENV_PREFIX) or upper in _ENV_NOT_SETTINGS:
            continue
        section = upper[len(ENV_PREFIX) :].split(ENV_NESTED_DELIMITER)[0].lower()
        if section not in sections:
            raise ConfigError(
                f"unknown environment variable {name}: {section!r} is not a settings section "
                f"(sections: {', '.join(sorted(sections))})"
            )


def _refuse_non_json_environment(
    settings_type: type[BaseSettings], environ: Mapping[str, str]
) -> None:
    """A variable for a list, mapping or section must hold JSON; say which one does not.

    pydantic-settings would raise its SettingsError naming only the top-level section.
    """
    for name, value in environ.items():
        upper = name.upper()
        if not upper.startswith(ENV_PREFIX) or upper in _ENV_NOT_SETTINGS:
            continue
        path = upper[len(ENV_PREFIX) :].lower().split(ENV_NESTED_DELIMITER)
        field = _field_at(settings_type, path)
        if field is None:
            continue
        kind = _json_kind(field.annotation)
        if kind is None:
            continue
        try:
            json.loads(value)
        except ValueError:
            example = _json_example(field)
            raise ConfigError(
                f"environment variable {name} ({'.'.join(path)}) takes JSON ({kind}"
                f"{f', e.g. {name}={example}' if example else ''}); got {value!r}"
            ) from None


def _field_at(model: type[BaseModel], path: list[str]) -> FieldInfo | None:
    """The field a variable's path names, through nested sections; None where the path leaves
    plain sections (a choice's members, a typo: validation names those)."""
    field = None
    for depth, part in enumerate(path):
        field = model.model_fields.get(part)
        if field is None:
            return None
        if depth == len(path) - 1:
            return field
        inner = field.annotation
        if not (isinstance(inner, type) and issubclass(inner, BaseModel)):
            return None
        model = inner
    return field


def _json_kind(annotation: Any) -> str | None:
    """'a list' / 'a mapping' for annotations pydantic-settings decodes as JSON; else None."""
    origin = get_origin(annotation)
    if origin is Annotated:
        return _json_kind(get_args(annotation)[0])
    if origin is Union or origin is types.UnionType:
        kinds = [_json_kind(member) for member in get_args(annotation)]
        return next((kind for kind in kinds if kind), None)
    if origin in (list, tuple, set, frozenset):
        return "a list"
    if origin is dict or (isinstance(annotation, type) and issubclass(annotation, BaseModel)):
        return "a mapping"
    return None


def _json_example(field: FieldInfo) -> str | None:
    """The field's default as the JSON a variable would hold, quoted for a shell; None when it
    is empty or too long to read in one line (a whole section)."""
    default = field.get_default(call_default_factory=True)
    try:
        text = json.dumps(default)
    except TypeError:  # a section's model: its JSON is a page, not an example
        return None
    return f"'{text}'" if default and len(text) <= 60 else None
