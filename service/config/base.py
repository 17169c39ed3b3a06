from pydantic import BaseModel, ConfigDict


class ConfigModel(BaseModel):
    """Every config section forbids unknown keys, so a mistyped key is an error, not a default."""

    model_config = ConfigDict(extra="forbid", validate_default=True)
