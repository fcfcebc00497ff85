"""docker-compose.yml and the Dockerfile: the same roles as `comets up`, each a command the image runs,
the router image pinned to the Python package's Zenoh; `docker compose config` (or Debian's `docker-compose
config`) accepts the file."""

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

ROOT = Path(__file__).resolve().parents[1]
COMPOSE = yaml.safe_load((ROOT / "docker-compose.yml").read_text())
PYPROJECT = (ROOT / "pyproject.toml").read_text()


def without_options(argv, *names):
    out, skip = [], False
    for arg in argv:
        if skip:
            skip = False
        elif arg in names:
            skip = True
        else:
            out.append(arg)
    return tuple(out)


def test_the_services_are_the_roles_of_comets_up():
    from bbcs.cli.up import contributed_roles
    roles = {without_options(argv, "--scenario", "--epoch-ns", "--port")
             for _, _, argv in contributed_roles({"dashboard_port": 8080})}
    services = {name: s for name, s in COMPOSE["services"].items() if name != "router"}
    commands = {without_options(s["command"], "--scenario", "--data", "--host", "--port") for s in services.values()}
    assert commands == roles | {("store",)}
    assert services["dashboard"]["command"][-4:] == ["--host", "0.0.0.0", "--port", "8080"]   # reachable in its container
    assert services["store"]["volumes"][0] == "store-data:/data" and "store-data" in COMPOSE["volumes"]


def test_the_image_services_scale():
    """`docker compose up --scale aiip=2`: no fixed container name or host port on the image services."""
    from aiip_services.cli import up_roles
    (_, _, argv), = up_roles({})
    assert argv == COMPOSE["services"]["aiip"]["command"] == ["services", "run", "stabiliser", "georef", "tracker",
                                                              "fire"]
    assert not {"container_name", "ports", "hostname"} & set(COMPOSE["services"]["aiip"])


def test_every_service_runs_a_command_the_image_has():
    from bbcs.cli import _load_plugins, app
    _load_plugins()
    runner = CliRunner()
    for name, service in COMPOSE["services"].items():
        if name == "router":
            continue
        argv = [re.sub(r"\$\{[A-Z_]+:-([^}]*)\}", r"\1", arg) for arg in service["command"]]
        done = runner.invoke(app, [*argv, "--help"])
        assert done.exit_code == 0, (name, argv, done.output)


def test_the_router_image_is_the_python_package_s_zenoh_and_every_package_is_in_the_image():
    pinned = re.search(r'"eclipse-zenoh==([0-9.]+)"', PYPROJECT).group(1)
    assert COMPOSE["services"]["router"]["image"] == f"eclipse/zenoh:{pinned}"
    dockerfile = (ROOT / "Dockerfile").read_text()
    packages = re.search(r'include = \[([^\]]*)\]', PYPROJECT).group(1)
    for package in re.findall(r'"(\w+)\*"', packages):
        assert f"COPY {package} {package}" in dockerfile


def compose_command() -> list[str] | None:
    """Docker's compose plugin, else Debian's docker-compose (which validates the same file), else None."""
    docker = shutil.which("docker")
    if docker is not None and subprocess.run([docker, "compose", "version"], capture_output=True).returncode == 0:
        return [docker, "compose"]
    legacy = shutil.which("docker-compose")
    return [legacy] if legacy is not None else None


def test_docker_compose_accepts_the_file(tmp_path):
    compose = compose_command()
    if compose is None:
        pytest.skip("neither docker compose nor docker-compose is installed (make test installs Debian's)")
    secrets = tmp_path / "secrets"                   # the env files the services name must exist
    made = subprocess.run([sys.executable, "-m", "bbcs", "secrets", "--out", str(secrets), "--uav", "karma",
                           "--uav", "marvin", "--uav", "heron"], capture_output=True, text=True, timeout=60)
    assert made.returncode == 0, made.stderr
    done = subprocess.run([*compose, "-f", str(ROOT / "docker-compose.yml"), "config", "--quiet"],
                          capture_output=True, text=True, timeout=60,
                          env={**os.environ, "COMETS_EPOCH_NS": "1", "COMETS_SECRETS": str(secrets)})
    assert done.returncode == 0, done.stderr
