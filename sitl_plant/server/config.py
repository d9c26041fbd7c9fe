"""Loading the plant's configuration file (YAML or JSON), validated like a mission."""

from __future__ import annotations

from pathlib import Path

from pydantic import ValidationError

from sitl_plant.params import PlantConfig


def load_plant_config(path: Path | None, load_mass_kg: float | None = None,
                      model: str | None = None) -> PlantConfig:
    """The config at ``path`` (defaults when None), with optional load-mass and plant-model
    (``paper`` | ``realistic``) overrides.

    Raises ``ValueError`` naming the offending field.
    """
    from mission.schema import MissionError, format_errors, read_mapping

    data: dict = {}
    if path is not None:
        try:
            data = read_mapping(Path(path))
        except MissionError as e:
            raise ValueError(str(e)) from None
    if load_mass_kg is not None:
        data = {**data, "vehicle": {**data.get("vehicle", {}), "load_mass_kg": load_mass_kg}}
    if model is not None:
        data = {**data, "realism": {**data.get("realism", {}), "model": model}}
    try:
        return PlantConfig.model_validate(data)
    except ValidationError as e:
        raise ValueError(f"{path or 'plant config'}: invalid\n{format_errors(e)}") from None
