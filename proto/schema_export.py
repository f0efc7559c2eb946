"""JSON Schema files for every message, for clients that do not use Python."""

from __future__ import annotations

import json
from pathlib import Path

from .messages import ALL_MESSAGES, Envelope

SCHEMA_DIR = Path(__file__).parent / "schema"


def schema_documents() -> dict[str, str]:
    """File name -> JSON text, one per top-level message (validation schema, field aliases)."""
    documents = {}
    for message in ALL_MESSAGES:
        schema = message.model_json_schema(by_alias=True, mode="validation")
        schema["$id"] = f"https://fleetsight.dev/schema/{_file_name(message)}"
        schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
        documents[_file_name(message)] = json.dumps(schema, indent=2, sort_keys=True) + "\n"
    return documents


def write_schemas(directory: Path = SCHEMA_DIR) -> list[Path]:
    directory.mkdir(parents=True, exist_ok=True)
    written = []
    for name, text in schema_documents().items():
        path = directory / name
        path.write_text(text, encoding="utf-8")
        written.append(path)
    return written


def stale_schemas(directory: Path = SCHEMA_DIR) -> list[str]:
    """Names of schema files that are missing or differ from what the models generate."""
    stale = []
    for name, text in schema_documents().items():
        path = directory / name
        if not path.exists() or path.read_text(encoding="utf-8") != text:
            stale.append(name)
    return stale


def _file_name(message: type[Envelope]) -> str:
    return f"{message.__name__}.json"
