"""The live web monitor (docs/webmonitor.md): ``run_web_monitor`` serves a page that shows a
vehicle's telemetry from the Zenoh bus and sends its commands through the router's access
control."""

from longline.tools.webmonitor.server import planned_route, run_web_monitor

__all__ = ["planned_route", "run_web_monitor"]
