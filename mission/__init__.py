"""mission: what a mission is — schema, validation, loading, and the example missions."""

from mission.schema import Mission, MissionError, load_mission

__all__ = ["Mission", "MissionError", "load_mission"]
