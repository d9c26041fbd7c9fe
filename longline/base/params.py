"""How a parameter is declared: once, with its unit, default, allowed range and meaning.

Every tunable of the plant, the controller and the trajectory is a field of a pydantic model
built with :func:`param`. The unit and range are part of the JSON schema
(``longline params`` prints them), validation happens when a mission or a config is loaded,
and a bad value is an error naming the field. The core never sees these models: they are
converted once into the immutable tuples that the compiled equations take.
"""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, Field


class Params(BaseModel):
    """Base of every parameter block: frozen, strict types, no unknown keys, no NaN or infinity."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False, strict=True)


def param(default: Any, unit: str, ge: float | None = None, le: float | None = None,
          doc: str = "", gt: float | None = None, lt: float | None = None) -> Any:
    """A declared parameter: default, unit, range (``ge/gt``, ``le/lt``) and a description."""
    return Field(default, ge=ge, le=le, gt=gt, lt=lt, description=doc,
                 json_schema_extra={"unit": unit})


def describe(model: type[BaseModel], prefix: str = "") -> list[dict[str, Any]]:
    """Flatten a parameter model into rows ``name, default, unit, min, max, doc``."""
    rows: list[dict[str, Any]] = []
    for name, field in model.model_fields.items():
        ann = field.annotation
        if isinstance(ann, type) and issubclass(ann, BaseModel):
            rows += describe(ann, f"{prefix}{field.alias or name}.")
            continue
        extra = field.json_schema_extra if isinstance(field.json_schema_extra, dict) else {}
        lo = hi = None
        for m in field.metadata:
            lo = getattr(m, "ge", None) if getattr(m, "ge", None) is not None else (
                getattr(m, "gt", None) if getattr(m, "gt", None) is not None else lo)
            hi = getattr(m, "le", None) if getattr(m, "le", None) is not None else (
                getattr(m, "lt", None) if getattr(m, "lt", None) is not None else hi)
        rows.append({"name": prefix + (field.alias or name), "default": field.default, "unit": extra.get("unit", ""),
                     "min": lo, "max": hi, "doc": field.description or ""})
    return rows
