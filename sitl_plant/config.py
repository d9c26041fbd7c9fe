"""Loading the plant's configuration file (YAML or JSON), validated like a mission."""

from __future__ import annotations

from pathlib import Path

from pydantic import ValidationError

from sitl_plant.params import PlantConfig


def load_plant_config(path: Path | None, load_mass_kg: float | None = None) -> PlantConfig:
    """The config at ``path`` (defaults when None), with an optional load-mass override.

    Raises ``ValueError`` naming the offending field.
    """
    from mission.schema import MissionError, _format, read_mapping

    data: dict = {}
    if path is not None:
        try:
            data = read_mapping(Path(path))
        except MissionError as e:
            raise ValueError(str(e)) from None
    if load_mass_kg is not None:
        data = {**data, "vehicle": {**data.get("vehicle", {}), "load_mass_kg": load_mass_kg}}
    try:
        return PlantConfig.model_validate(data)
    except ValidationError as e:
        raise ValueError(f"{path or 'plant config'}: invalid\n{_format(e)}") from None
