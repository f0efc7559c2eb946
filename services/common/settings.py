"""Configuration: one YAML or TOML file for the whole system, FLEETSIGHT_* environment overrides.

Every model forbids unknown keys, so a typo is an error that names the key instead of a setting
silently ignored. Environment variables use ``__`` between levels and win over the file, e.g.
``FLEETSIGHT_GATEWAY__PORT=9000`` or ``FLEETSIGHT_ZENOH__CONNECT='["tcp/10.0.0.2:7447"]'``.
"""

from __future__ import annotations

import json
import os
import tomllib
from pathlib import Path
from typing import Annotated, Any, Literal, TypeVar, Union

import pydantic
import yaml
from pydantic import BaseModel, ConfigDict, Discriminator, Field, Tag
from pydantic_settings import BaseSettings, PydanticBaseSettingsSource, SettingsConfigDict

from .errors import ConfigError

ENV_PREFIX = "FLEETSIGHT_"
ENV_NESTED_DELIMITER = "__"
SUPERVISOR_PID_ENV = "FLEETSIGHT_SUPERVISOR_PID"
"""Set by `fleetsight up` in each child's environment: the supervisor's pid."""
# Variables with the prefix that configure the process itself rather than a settings field.
_ENV_NOT_SETTINGS = frozenset({SUPERVISOR_PID_ENV, "FLEETSIGHT_LOG_LEVEL"})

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
            return str(value.get("type", default))
        return str(getattr(value, "type", default))

    members = tuple(Annotated[model, Tag(tag)] for model, tag in zip(models, tags, strict=True))
    # A union built at run time: Union[...] over a tuple (the | operator has no tuple form).
    return Annotated[Union[members], Discriminator(tag_of)]  # noqa: UP007


class ZenohSettings(StrictModel):
    """How this process joins the Zenoh network (one session for the process's whole life)."""

    mode: Literal["client", "peer", "router"] = "client"
    connect: list[str] = Field(
        default_factory=lambda: ["tcp/127.0.0.1:7447"],
        description="endpoints to connect to, e.g. tcp/127.0.0.1:7447",
    )
    listen: list[str] = Field(default_factory=list, description="endpoints to listen on")
    multicast_scouting: bool = Field(
        False, description="discover peers by UDP multicast; off so nothing leaves loopback"
    )
    extra_config: dict[str, Any] = Field(
        default_factory=dict,
        description="raw Zenoh config entries (JSON5 paths to values) for anything not above",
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
    source = f"config file {path} with FLEETSIGHT_* overrides" if path else "configuration"
    try:
        return settings_type(**data)
    except pydantic.ValidationError as error:
        raise ConfigError(describe_validation_error(error, source)) from error


def describe_validation_error(error: pydantic.ValidationError, source: str) -> str:
    """One line per problem: the dotted key, what is wrong, and (for typos) the allowed keys."""
    lines = [f"invalid {source}:"]
    for problem in error.errors(include_url=False):
        key = ".".join(str(part) for part in problem["loc"])
        if problem["type"] == "extra_forbidden":
            lines.append(f"  {key}: unknown key")
        else:
            lines.append(f"  {key}: {problem['msg']} (got {problem.get('input')!r})")
    return "\n".join(lines)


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
