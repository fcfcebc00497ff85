"""`comets agent`: one simulated UAV of a scenario on the blackboard.

Registered through the ``comets.commands`` entry point; ``up_roles`` tells
``comets up`` which agent processes a scenario needs (``comets.up``).
"""

from __future__ import annotations

import signal
import threading
from typing import Annotated, Optional

import typer

from bbcs.board import Blackboard
from bbcs.cli import options
from bbcs.errors import BlackboardError
from uav_agents.agent import Agent
from uav_agents.errors import AgentError
from uav_agents.scenario import load_scenario

DEFAULT_SCENARIO = "gestosa_g520"


def agent(
    uav: Annotated[str, typer.Option("--uav", help="The vehicle of the scenario to run.")],
    scenario: Annotated[str, typer.Option(help="Scenario name (shipped) or YAML path.")] = DEFAULT_SCENARIO,
    speed: Annotated[float, typer.Option(help="Simulated seconds per wall-clock second.", min=0.01)] = 1.0,
    duration: Annotated[Optional[float], typer.Option(help="Simulated seconds to run (default: the "
                                                      "scenario's).", min=0.1)] = None,
    connect: options.Connect = None, listen: options.Listen = None, mode: options.Mode = None,
    config: options.Config = None, mission: options.Mission = None,
) -> None:
    """Run one simulated UAV: telemetry, frames, camera info, truth; obeys commands."""
    settings = options.settings(mission=mission, connect=connect, listen=listen, mode=mode, config=config)
    try:
        world_scenario = load_scenario(scenario)
        world_scenario.vehicle(uav)
    except AgentError as exc:
        raise options.fail(str(exc), 2) from None
    try:
        with Blackboard(settings, component=f"agent-{uav}") as board:
            runner = Agent(board, world_scenario, uav, speed=speed, duration_s=duration)
            for sig in (signal.SIGINT, signal.SIGTERM):
                signal.signal(sig, lambda *_: runner.stop())
            typer.echo(f"agent {uav} of {world_scenario.name} running at {speed}x (Ctrl-C to stop)", err=True)
            worker = threading.Thread(target=runner.run, name=f"agent-{uav}")
            worker.start()
            while worker.is_alive():
                worker.join(0.5)   # the main thread stays free for signals
    except BlackboardError as exc:
        raise options.fail(str(exc)) from None


def up_roles(choices: dict) -> list[tuple[str, str, list[str]]]:
    """(presence role, name, comets arguments) of the agents ``comets up`` starts."""
    name = choices.get("scenario") or DEFAULT_SCENARIO
    scenario = load_scenario(name)
    extra = []
    if choices.get("speed"):
        extra += ["--speed", str(choices["speed"])]
    if choices.get("duration"):
        extra += ["--duration", str(choices["duration"])]
    return [("agent", v.name, ["agent", "--scenario", name, "--uav", v.name, *extra]) for v in scenario.vehicles]


def register(app: typer.Typer) -> None:
    app.command()(agent)
