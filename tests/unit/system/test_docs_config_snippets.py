"""Every config the docs show is one the system settings take, so the docs cannot drift.

Read from README.md and deploy/*.yaml (the files themselves and the snippets in their comments):

- config snippets: fenced or indented YAML/JSON/TOML blocks and inline `code` that parse as a
  mapping, valid at one of the places in the settings where its keys live together: the root for
  `detector: {model: {type: colour_blob}}`, a camera entry for `source: {type: video, path:
  lab.mp4}`, a service section for `cameras: "*"`. Mappings whose keys live together nowhere
  (JSON outputs such as `{"runs": […]}`) are not configs, unless a key is a section (a typo beside
  it); key lists (`{"camera_id", "width"}`) are not either.
- `FLEETSIGHT_…=value` examples: set in the environment, the value must arrive at that key.
- dotted keys that begin with a section (`tracker.algorithm.world.proximity_gate_m`): a key a
  user can write, i.e. YAML nesting joined by dots; a quoted refusal (`gateway.prot: unknown key`)
  must be what the settings really say for that key.
"""

from __future__ import annotations

import json
import re
import shlex
import textwrap
import tomllib
import types
import typing
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pydantic
import pytest
import yaml
from support import REPO

from fleetsight.common.errors import ConfigError
from fleetsight.common.settings import load_settings
from fleetsight.settings import FleetSightSettings

DOCS = [REPO / "README.md", *sorted((REPO / "deploy").glob("*.yaml"))]
SECTIONS = set(FleetSightSettings.model_fields)
ENV_ASSIGNMENT = re.compile(r"\b(FLEETSIGHT_[A-Z0-9_]+)=('[^']*'|\"[^\"]*\"|[^\s`'\"]+)")
DOTTED_KEY = re.compile(r"^[a-z_]+(?:\.[A-Za-z0-9_]+)+$")
REFUSAL = re.compile(r"^([a-z_]+(?:\.[A-Za-z0-9_]+)+): unknown key$")


@dataclass(frozen=True)
class Snippet:
    where: str  # file:line, for the failure message
    text: str


def _prose(path: Path) -> str:
    """The text whose snippets count: Markdown as it is, YAML files' comments (lines kept)."""
    text = path.read_text()
    if path.suffix == ".md":
        return text
    return "\n".join(line.partition("#")[2] for line in text.splitlines())


def _line_of(text: str, offset: int) -> int:
    return text.count("\n", 0, offset) + 1


def _blank(match: re.Match[str]) -> str:
    """A fenced block cut out of the text, its line breaks kept (line numbers stay true)."""
    return "\n" * match[0].count("\n")


def _blocks(path: Path) -> Iterator[Snippet]:
    """Fenced blocks, and paragraphs indented by 4 or more (Markdown's indented code)."""
    text = _prose(path)
    for match in re.finditer(r"^[ \t]*```([a-z0-9]*)\n(.*?)^[ \t]*```", text, re.M | re.S):
        yield Snippet(f"{path.name}:{_line_of(text, match.start())}", textwrap.dedent(match[2]))
    outside = re.sub(r"^[ \t]*```.*?^[ \t]*```", _blank, text, flags=re.M | re.S)
    for match in re.finditer(r"(?:^(?: {4,}|\t)\S.*\n?)+", outside, re.M):
        yield Snippet(f"{path.name}:{_line_of(outside, match.start())}", textwrap.dedent(match[0]))


def _inline(path: Path) -> Iterator[Snippet]:
    text = _prose(path)
    outside = re.sub(r"```.*?```", _blank, text, flags=re.S)
    for match in re.finditer(r"(?<!`)`([^`\n]+(?:\n[^`\n]+)?)`(?!`)", outside):
        yield Snippet(f"{path.name}:{_line_of(outside, match.start())}", match[1].strip())


def _parse(text: str) -> Any:
    for parse in (json.loads, yaml.safe_load, tomllib.loads):
        try:
            return parse(text)
        except (ValueError, yaml.YAMLError, tomllib.TOMLDecodeError):
            continue
    return None


def _is_mapping_snippet(value: Any) -> bool:
    return (
        isinstance(value, dict)
        and bool(value)
        and all(isinstance(key, str) and key.isidentifier() for key in value)
        and any(item is not None for item in value.values())  # {"a", "b"}: a key list
    )


# --- where keys live: every model reachable from the system settings, with its path -------------


def _models_in(annotation: Any) -> Iterator[tuple[type[pydantic.BaseModel], str | None, bool]]:
    """(model, its `type` tag or None, inside a list) for each model an annotation can hold."""
    origin = typing.get_origin(annotation)
    if origin is typing.Annotated:
        yield from _models_in(typing.get_args(annotation)[0])
    elif origin in (typing.Union, types.UnionType):
        for member in typing.get_args(annotation):
            yield from _models_in(member)
    elif origin is list:
        for model, tag, _ in _models_in(typing.get_args(annotation)[0]):
            yield model, tag, True
    elif isinstance(annotation, type) and issubclass(annotation, pydantic.BaseModel):
        field = annotation.model_fields.get("type")
        tag = field.default if field is not None and isinstance(field.default, str) else None
        yield annotation, tag, False


@dataclass(frozen=True)
class Place:
    """A model in the settings tree: how to wrap a snippet of its keys into a whole config."""

    model: type[pydantic.BaseModel]
    steps: tuple[tuple[str, str | None, bool], ...]  # (field, the model's tag, a list entry)

    def wrap(self, snippet: dict[str, Any]) -> dict[str, Any]:
        value: Any = dict(snippet)
        for index in range(len(self.steps) - 1, -1, -1):
            name, tag, listed = self.steps[index]
            if tag is not None and isinstance(value, dict):
                value.setdefault("type", tag)  # a union member: chosen by its tag
            value = {name: [value] if listed else value}
        return value


def _places() -> list[Place]:
    found: list[Place] = []
    pending = [Place(FleetSightSettings, ())]
    while pending:
        place = pending.pop()
        found.append(place)
        if len(place.steps) > 8:
            continue
        for name, field in place.model.model_fields.items():
            for model, tag, listed in _models_in(field.annotation):
                pending.append(Place(model, (*place.steps, (name, tag, listed))))
    return found


PLACES = _places()


def _validate(config: dict[str, Any], tmp_path: Path) -> FleetSightSettings:
    path = tmp_path / "snippet.json"
    path.write_text(json.dumps(config))
    return load_settings(FleetSightSettings, path)


def _config_snippets() -> list[tuple[Snippet, dict[str, Any]]]:
    snippets = []
    for path in DOCS:
        for snippet in [*_blocks(path), *_inline(path)]:
            value = _parse(snippet.text)
            if _is_mapping_snippet(value):
                snippets.append((snippet, value))
    return snippets


CONFIG_SNIPPETS = _config_snippets()


@pytest.fixture(autouse=True)
def _files_the_docs_name(tmp_path, monkeypatch):
    """The docs' configs name files relative to where `fleetsight` runs (the quick start's
    cam0.json, written by `fleetsight calibrate`): the snippets are read from a folder that has
    them."""
    from fleetsight.common.calibration import CameraCalibration
    from fleetsight.common.calibration_file import write_calibration

    write_calibration(CameraCalibration(camera_id="cam0"), tmp_path / "cam0.json")
    monkeypatch.chdir(tmp_path)


@pytest.fixture(autouse=True)
def _no_environment_overrides(monkeypatch):
    import os

    for name in list(os.environ):
        if name.upper().startswith("FLEETSIGHT_"):
            monkeypatch.delenv(name)


@pytest.mark.parametrize("path", [p for p in DOCS if p.suffix == ".yaml"], ids=lambda p: p.name)
def test_every_deploy_config_file_is_valid(path):
    load_settings(FleetSightSettings, path)


def test_the_docs_hold_config_snippets_to_check():
    # The extraction itself must find the README's examples, or every test below passes vacuously.
    texts = [snippet.text for snippet, _ in CONFIG_SNIPPETS]
    assert "detector: {model: {type: colour_blob}}" in texts
    assert any(text.startswith("detector:\n  model: {type: network") for text in texts)
    assert any("source: {type: video, path: lab.mp4}" == text for text in texts)


@pytest.mark.parametrize(
    "snippet, value", CONFIG_SNIPPETS, ids=[s.where for s, _ in CONFIG_SNIPPETS]
)
def test_every_config_snippet_is_valid_where_its_keys_live(snippet, value, tmp_path):
    # The root is a place too: a snippet of sections is a whole config.
    places = [p for p in PLACES if set(value) <= set(p.model.model_fields)]
    if not places:
        # Keys that live together nowhere: not a config (a JSON output), unless one is a section.
        assert not set(value) & SECTIONS, f"{snippet.where}: `{snippet.text}`: unknown keys"
        return
    problems = []
    for place in places:
        try:
            _validate(place.wrap(value), tmp_path)
            return
        except ConfigError as error:
            problems.append(str(error))
    pytest.fail(f"{snippet.where}: `{snippet.text}` is valid nowhere: {problems}")


def _env_examples() -> list[tuple[str, str, str]]:
    examples = []
    for path in DOCS:
        text = path.read_text()
        for match in ENV_ASSIGNMENT.finditer(text):
            (value,) = shlex.split(match[2])
            examples.append((f"{path.name}:{_line_of(text, match.start())}", match[1], value))
    return examples


ENV_EXAMPLES = _env_examples()


def test_the_docs_hold_environment_examples_to_check():
    assert {"FLEETSIGHT_GATEWAY__PORT", "FLEETSIGHT_ZENOH__CONNECT"} <= {
        n for _, n, _ in ENV_EXAMPLES
    }


@pytest.mark.parametrize("where, name, value", ENV_EXAMPLES, ids=[w for w, _, _ in ENV_EXAMPLES])
def test_every_environment_example_sets_its_key(where, name, value, monkeypatch):
    monkeypatch.setenv(name, value)
    try:
        settings = load_settings(FleetSightSettings)
    except ConfigError as error:
        pytest.fail(f"{where}: {name}={value} is refused: {error}")
    node: Any = settings
    for part in name.removeprefix("FLEETSIGHT_").lower().split("__"):
        node = node[int(part)] if isinstance(node, list) else getattr(node, part)
    expected = yaml.safe_load(value)
    node = _revealed(node)
    assert node == expected or str(node) == str(expected), f"{where}: {name} gave {node!r}"


def _revealed(node: Any) -> Any:
    """Secrets (tokens, passwords) compared by their value, not by their masked text."""
    if isinstance(node, list):
        return [_revealed(item) for item in node]
    return node.get_secret_value() if isinstance(node, pydantic.SecretStr) else node


def _key_exists(parts: list[str]) -> bool:
    """Whether a dotted path names a key a user can write (list entries by index)."""
    candidates: list[type[pydantic.BaseModel]] = [FleetSightSettings]
    for index, part in enumerate(parts):
        if part.isdigit():
            continue
        following = []
        for model in candidates:
            field = model.model_fields.get(part)
            if field is None:
                continue
            models = [m for m, _, _ in _models_in(field.annotation)]
            if index == len(parts) - 1:
                return True
            following.extend(models)
        if not following:
            return False
        candidates = following
    return True


def _dotted_keys() -> list[tuple[str, str]]:
    keys = []
    for path in DOCS:
        for snippet in _inline(path):
            refusal = REFUSAL.match(snippet.text)
            text = refusal[1] if refusal else snippet.text
            if DOTTED_KEY.match(text) and text.split(".")[0] in SECTIONS:
                keys.append((snippet.where, snippet.text))
    return keys


DOTTED_KEYS = _dotted_keys()


@pytest.mark.parametrize("where, text", DOTTED_KEYS, ids=[w for w, _ in DOTTED_KEYS])
def test_every_dotted_key_is_one_a_user_can_write(where, text, tmp_path):
    refusal = REFUSAL.match(text)
    if refusal is None:
        assert _key_exists(text.split(".")), f"{where}: `{text}` is no key of the settings"
        return
    # A quoted refusal: writing that key (its YAML nesting) must give exactly that message.
    *parents, last = refusal[1].split(".")
    assert _key_exists(parents), f"{where}: `{text}`: {'.'.join(parents)} is no key to write under"
    config: Any = {last: 1}
    for part in reversed(parents):
        config = [config] if part.isdigit() else {part: config}
    with pytest.raises(ConfigError) as caught:
        _validate(config, tmp_path)
    assert f"  {text}" in str(caught.value).splitlines(), (
        f"{where}: the settings say {caught.value}"
    )
