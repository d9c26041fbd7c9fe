"""The ``longline`` command line: one typer app assembled from the command groups.

Exit codes: 0 success; 1 the command ran but the flight failed (diverged, timed out or not
stable); 2 bad input (mission file, flag): nothing was flown; 3 a server (a vehicle, a Dask
scheduler) did not answer.

The groups (each a module of plain command functions, registered here in the order
``longline --help`` lists them): ``sim_cmds`` (sim, sweep, bench, validate, params),
``plant_cmds`` (plant), ``companion_cmds`` (companion, fly), ``zenoh_cmds`` (mission, cmd,
monitor, router, zenoh-credentials), ``tools_cmds`` (ping, proxy, chaos, keygen, fuzz);
``common`` holds what they share (consoles, exit codes, mission loading, signing and Zenoh flags).
"""

from __future__ import annotations

import sys

import typer

from longline.cli import companion_cmds, log_cmds, plant_cmds, sim_cmds, tools_cmds, zenoh_cmds
from longline.cli.common import EXIT_BAD_INPUT, EXIT_FLIGHT_FAILED, EXIT_OK, VersionFlag, err, out  # noqa: F401

app = typer.Typer(add_completion=False, no_args_is_help=True,
                  help="longline: a quadrotor carrying a cable-suspended load of unknown mass.")


@app.callback()
def _root(version: VersionFlag = False) -> None:
    """longline: a quadrotor carrying a cable-suspended load of unknown mass."""


for _name, _fn in (
    (None, sim_cmds.sim), (None, sim_cmds.sweep), (None, sim_cmds.bench), (None, sim_cmds.validate),
    (None, sim_cmds.params), (None, log_cmds.log),
    (None, plant_cmds.plant),
    (None, companion_cmds.companion), (None, companion_cmds.fly),
    (None, zenoh_cmds.cmd), (None, zenoh_cmds.monitor), (None, zenoh_cmds.router),
    ("zenoh-credentials", zenoh_cmds.zenoh_credentials_cmd),
    (None, tools_cmds.ping), (None, tools_cmds.proxy), (None, tools_cmds.keygen), (None, tools_cmds.fuzz),
):
    app.command(_name)(_fn)
app.add_typer(zenoh_cmds.mission_app, name="mission")
app.add_typer(tools_cmds.chaos_app, name="chaos")


def main() -> None:
    app()


if __name__ == "__main__":
    sys.exit(main())
