"""`comets agent` and `comets world`: the simulated UAVs and their world.

Registered through the ``comets.commands`` entry point; ``up_roles`` tells
``comets up`` which processes a scenario needs (``comets.up``), all on one
epoch so their simulated clocks agree.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated, Optional

import typer

from bbcs.cli import options
from bbcs.messages import UavKind
from bbcs.cli.roles import run_until_stopped
from uav_agents.agent import Agent
from geometry.errors import RecordingError
from uav_agents.errors import AgentError
from geometry.recorded import recording
from uav_agents.replay import Replayer
from uav_agents.scenario import Scenario, load_scenario
from uav_agents.world_service import WorldService

DEFAULT_SCENARIO = "gestosa_g520"
STARTUP_SLACK_S = 5.0
"""``comets up`` sets the epoch this far ahead, so every role is ready at t = 0."""

ScenarioOpt = Annotated[str, typer.Option(help="Scenario name (shipped) or YAML path.")]
Speed = Annotated[float, typer.Option(help="Simulated seconds per wall-clock second.", min=0.01)]
Duration = Annotated[Optional[float], typer.Option(help="Simulated seconds to run (default: the scenario's).",
                                                    min=0.1)]
Epoch = Annotated[Optional[int], typer.Option("--epoch-ns", envvar="COMETS_EPOCH_NS",
                                              help="UTC ns of simulated t = 0 (default: now); processes of one "
                                                   "run share it.")]


def _scenario(name: str) -> Scenario:
    try:
        return load_scenario(name)
    except AgentError as exc:
        raise options.fail(str(exc), 2) from None


def agent(
    uav: Annotated[Optional[str], typer.Option("--uav", help="The vehicle of the scenario to run "
                                               "(with --replay: the name to publish under, default replay).")] = None,
    scenario: ScenarioOpt = DEFAULT_SCENARIO, speed: Speed = 1.0, duration: Duration = None,
    epoch_ns: Epoch = None,
    replay: Annotated[Optional[Path], typer.Option(help="Publish a folder of recorded frames instead "
                                                   "(rgb/ and thermal/ with tiff/, or images).")] = None,
    rate: Annotated[float, typer.Option(help="With --replay: images per second.", min=0.01)] = 1.0,
    height_agl: Annotated[float, typer.Option(help="With --replay: height of the first image above the "
                                              "ground, metres; needed when the images record none (FLAME 3).")] = 0.0,
    mavlink: Annotated[Optional[str], typer.Option(help="A real autopilot instead: its MAVLink link as MAVLink tools "
                                                   "take it (udpin:0.0.0.0:14550, tcp:HOST:5760, /dev/ttyUSB0,57600).")]
    = None,
    camera: Annotated[Optional[Path], typer.Option(help="With --mavlink: the camera's CameraInfo as JSON (intrinsics, "
                                                   "pan-tilt limits); its name is the file's 'camera' field, else "
                                                   "'visual'.", exists=True, dir_okay=False)] = None,
    kind: Annotated[Optional[UavKind], typer.Option(help="With --mavlink: the vehicle's kind (default: from its "
                                                    "MAV_TYPE: airship, else helicopter).")] = None,
    link_timeout: Annotated[float, typer.Option(help="With --mavlink: seconds without a heartbeat before the link "
                                                "is lost.", min=0.5)] = 3.0,
    video: Annotated[Optional[str], typer.Option(help="With --mavlink: the camera's live video, a URL FFmpeg opens "
                                                 "(rtsp://..., udp://0.0.0.0:5600, a file).")] = None,
    video_hz: Annotated[float, typer.Option(help="With --video: frames a second put on the blackboard.", min=0.1,
                                            max=30)] = 5.0,
    video_latency: Annotated[float, typer.Option(help="With --video: the camera's delay from exposure to the host, "
                                                 "s (measure it once by filming a clock).", min=0.0, max=10.0)] = 0.0,
    max_range_km: Annotated[float, typer.Option(help="With --mavlink: positions farther than this from the mission's "
                                                "origin are refused.", min=0.1)] = 100.0,
    max_rate_hz: Annotated[float, typer.Option(help="With --mavlink: telemetry samples published a second at most.",
                                               min=0.1, max=1000)] = 50.0,
    connect: options.Connect = None, listen: options.Listen = None, mode: options.Mode = None,
    config: options.Config = None, mission: options.Mission = None,
) -> None:
    """Run one simulated UAV (telemetry, frames, camera info, truth; obeys commands), or replay a recording."""
    settings = options.settings(mission=mission, connect=connect, listen=listen, mode=mode, config=config)
    if mavlink is not None:
        _mavlink_agent(settings, mavlink, uav, camera, kind, link_timeout, (video, video_hz, video_latency),
                       max_range_m=max_range_km * 1000, max_rate_hz=max_rate_hz)
        return
    if replay is not None:
        name = uav or "replay"
        try:
            images = recording(replay)          # refuse an empty or missing folder before joining
        except (AgentError, RecordingError) as exc:
            raise options.fail(str(exc), 2) from None
        run_until_stopped(settings, f"agent-{name}",
                          lambda board: Replayer(board, replay, uav=name, rate_hz=rate, height_agl_m=height_agl,
                                                 start_ns=epoch_ns),
                          f"replaying {len(images)} images of {replay} as {name}", errors=(AgentError, RecordingError))
        return
    if uav is None:
        raise options.fail("--uav is needed (or --replay DIR)", 2)
    world = _scenario(scenario)
    try:
        world.vehicle(uav)
    except AgentError as exc:
        raise options.fail(str(exc), 2) from None
    run_until_stopped(settings, f"agent-{uav}",
                      lambda board: Agent(board, world, uav, speed=speed, duration_s=duration, start_ns=epoch_ns),
                      f"agent {uav} of {world.name} running at {speed}x (Ctrl-C to stop)", errors=(AgentError, RecordingError))


def _mavlink_agent(settings, url: str, uav: str | None, camera_file: Path | None, kind, link_timeout: float,
                   video: tuple[str | None, float, float], **bounds: float) -> None:
    from uav_agents.mavlink_agent import MavlinkAgent, camera_info_from

    if uav is None:
        raise options.fail("--uav is needed with --mavlink (the name the drone goes by on the blackboard)", 2)
    try:
        info = camera_info_from(camera_file, uav) if camera_file is not None else None
    except AgentError as exc:
        raise options.fail(f"--camera {exc}", 2) from None
    run_until_stopped(settings, f"agent-{uav}",
                      lambda board: MavlinkAgent(board, url, uav, kind=kind, camera=info, link_timeout_s=link_timeout,
                                                 video=video[0], video_hz=video[1], video_latency_s=video[2],
                                                 **bounds),
                      f"agent {uav} on the MAVLink link {url} (Ctrl-C to stop)", errors=(AgentError,))


def world(
    scenario: ScenarioOpt = DEFAULT_SCENARIO, speed: Speed = 1.0, duration: Duration = None,
    epoch_ns: Epoch = None,
    connect: options.Connect = None, listen: options.Listen = None, mode: options.Mode = None,
    config: options.Config = None, mission: options.Mission = None,
) -> None:
    """Run the world of a scenario: the fire's truth (front, burnt area, behaviour)."""
    settings = options.settings(mission=mission, connect=connect, listen=listen, mode=mode, config=config)
    spec = _scenario(scenario)
    run_until_stopped(settings, "world",
                      lambda board: WorldService(board, spec, speed=speed, duration_s=duration, start_ns=epoch_ns),
                      f"world of {spec.name} running at {speed}x (Ctrl-C to stop)", errors=(AgentError, RecordingError))


def up_roles(choices: dict) -> list[tuple[str, str, list[str]]]:
    """(presence role, name, comets arguments) of the world and agents ``comets up`` starts."""
    name = choices.get("scenario") or DEFAULT_SCENARIO
    scenario = load_scenario(name)
    epoch = choices.get("epoch_ns") or time.time_ns() + int(STARTUP_SLACK_S * 1e9)
    common = ["--scenario", name, "--epoch-ns", str(epoch)]
    if choices.get("speed"):
        common += ["--speed", str(choices["speed"])]
    if choices.get("duration"):
        common += ["--duration", str(choices["duration"])]
    return [("world", scenario.name, ["world", *common])] + \
        [("agent", v.name, ["agent", "--uav", v.name, *common]) for v in scenario.vehicles]


def register(app: typer.Typer) -> None:
    app.command()(agent)
    app.command()(world)
