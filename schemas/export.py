"""JSON Schema of every message, for consumers in other languages."""

from __future__ import annotations

import json
from pathlib import Path

from schemas.base import Header
from schemas.messages import MESSAGES


def envelope_schema() -> dict[str, object]:
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": "fusewatch envelope",
        "description": "msgpack map carried by every fusewatch key",
        "type": "object",
        "properties": {
            "schema": {"type": "string", "enum": sorted(MESSAGES)},
            "header": Header.model_json_schema(),
            "body": {"type": "object", "description": "the message named by 'schema' (see its file)"},
        },
        "required": ["schema", "header", "body"],
    }


def export(directory: Path) -> list[Path]:
    directory.mkdir(parents=True, exist_ok=True)
    written = []
    for name, cls in sorted(MESSAGES.items()):
        schema = cls.model_json_schema()
        schema["$id"] = name
        schema["x-fusewatch-schema"] = name
        path = directory / (name.replace("/", ".v") + ".json")
        path.write_text(json.dumps(schema, indent=2) + "\n")
        written.append(path)
    path = directory / "Envelope.json"
    path.write_text(json.dumps(envelope_schema(), indent=2) + "\n")
    written.append(path)
    return written
