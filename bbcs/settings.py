"""One settings object per process: flags, then ``COMETS_*`` environment
variables, then a YAML file (``COMETS_SETTINGS_FILE``), then defaults.

Nested fields read from the environment with a double underscore, e.g.
``COMETS_ZENOH__CONNECT='["tcp/10.0.0.2:7447"]'``.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Literal

import zenoh
from pydantic import BaseModel, Field
from pydantic_settings import BaseSettings, PydanticBaseSettingsSource, SettingsConfigDict, YamlConfigSettingsSource

from bbcs.access import read_access
from bbcs.codec import DEFAULT_MAX_PAYLOAD_BYTES
from bbcs.errors import SessionError
from bbcs.images import DEFAULT_MAX_IMAGE_PIXELS
from bbcs.messages import Segment

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
Mode = Literal["peer", "client", "router"]


class ZenohSettings(BaseModel):
    """How a process joins the Zenoh key space.

    Without a Zenoh config file the defaults are: client mode, connect to the
    local router on :data:`DEFAULT_ENDPOINT`, multicast scouting off. With a
    file (``-c``), only what is set explicitly overrides it.
    """

    mode: Mode | None = None
    connect: list[str] | None = None
    listen: list[str] | None = None
    config_file: Path | None = None
    multicast_scouting: bool | None = None
    user: str | None = None
    """Who this process is to the router (``bbcs.access``: ``uav-karma``, ``ground``, ...)."""
    password: str | None = Field(None, repr=False)
    access: Path | None = None
    """A router's folder of users and rules (``comets access init``): it then authenticates every client
    and filters what each may do."""
    tls: Path | None = None
    """A folder of certificates (``comets certs``) for ``tls/`` endpoints, both sides verified (mutual TLS)."""
    tls_name: str | None = None
    """Whose certificate in ``tls`` is this process's (default: ``user``, or ``router`` for a router)."""
    shared_memory: bool | None = None
    """Whether large payloads (frames, masks, maps: above 3 kB) may travel through shared memory to the
    sessions of this host (Zenoh's transport optimisation: a frame is written once into a pool in
    ``/dev/shm`` and handed on by reference; a link to another host, or a session that cannot map the
    pool, carries the bytes as before). None: as the Zenoh config file says, else Zenoh's default (on)."""

    def to_config(self, *, default_mode: Mode = "client") -> zenoh.Config:
        """Build the Zenoh configuration these settings describe."""
        if self.config_file is not None:
            try:
                config = zenoh.Config.from_file(str(self.config_file))
            except Exception as exc:  # zenoh raises its own ZError
                raise SessionError(f"cannot read Zenoh config {self.config_file}: {exc}") from exc
            mode, connect, listen, scouting = self.mode, self.connect, self.listen, self.multicast_scouting
        else:
            config = zenoh.Config()
            mode = self.mode or default_mode
            connect = self.connect if self.connect is not None else ([] if mode == "router" else [DEFAULT_ENDPOINT])
            listen = self.listen if self.listen is not None else ([DEFAULT_ENDPOINT] if mode == "router" else [])
            scouting = bool(self.multicast_scouting)
        try:
            if mode is not None:
                config.insert_json5("mode", json.dumps(mode))
            if connect is not None:
                config.insert_json5("connect/endpoints", json.dumps(connect))
            if listen is not None:
                config.insert_json5("listen/endpoints", json.dumps(listen))
            if scouting is not None:
                config.insert_json5("scouting/multicast/enabled", json.dumps(scouting))
            config.insert_json5("scouting/gossip/enabled", json.dumps(mode != "client"))
            if self.shared_memory is not None:
                config.insert_json5("transport/shared_memory/enabled", json.dumps(self.shared_memory))
            if self.user is not None:
                config.insert_json5("transport/auth/usrpwd/user", json.dumps(self.user))
                config.insert_json5("transport/auth/usrpwd/password", json.dumps(self.password or ""))
            if self.tls is not None:
                self._insert_tls(config, mode)
            if self.access is not None:
                credentials, rules = read_access(self.access)
                config.insert_json5("transport/auth/usrpwd/dictionary_file", json.dumps(str(credentials)))
                config.insert_json5("access_control", json.dumps(rules))
        except FileNotFoundError as exc:
            raise SessionError(str(exc)) from exc
        except Exception as exc:
            raise SessionError(f"invalid Zenoh setting: {exc}") from exc
        return config


    def _insert_tls(self, config: zenoh.Config, mode: Mode | None) -> None:
        name = self.tls_name or ("router" if mode == "router" else self.user or "client")
        files = {"root_ca_certificate": self.tls / "ca.pem", "key": self.tls / f"{name}-key.pem",
                 "certificate": self.tls / f"{name}.pem"}
        for path in files.values():
            if not path.is_file():
                raise FileNotFoundError(f"{path} is missing: create it with `comets certs --out {self.tls}`")
        tls = "transport/link/tls"
        config.insert_json5(f"{tls}/root_ca_certificate", json.dumps(str(files["root_ca_certificate"])))
        config.insert_json5(f"{tls}/enable_mtls", "true")
        for side in ("listen", "connect"):          # a router also connects to other routers
            config.insert_json5(f"{tls}/{side}_private_key", json.dumps(str(files["key"])))
            config.insert_json5(f"{tls}/{side}_certificate", json.dumps(str(files["certificate"])))


class Settings(BaseSettings):
    """Everything a COMETS process is configured with."""

    model_config = SettingsConfigDict(env_prefix="COMETS_", env_nested_delimiter="__", extra="ignore")

    mission: Segment = "demo"
    zenoh: ZenohSettings = Field(default_factory=ZenohSettings)
    max_payload_bytes: int = Field(DEFAULT_MAX_PAYLOAD_BYTES, gt=0)
    max_image_pixels: int = Field(DEFAULT_MAX_IMAGE_PIXELS, gt=0)
    """Images larger than this (width × height, as their header declares) are refused before decoding."""
    max_cameras_per_uav: int = Field(8, gt=0)
    """Camera streams a UAV may open: services and stores refuse (and report) frames of more."""
    error_report_interval_s: float = Field(1.0, ge=0)
    data_dir: Path = Path(".comets/store")

    @classmethod
    def settings_customise_sources(
        cls,
        settings_cls: type[BaseSettings],
        init_settings: PydanticBaseSettingsSource,
        env_settings: PydanticBaseSettingsSource,
        dotenv_settings: PydanticBaseSettingsSource,
        file_secret_settings: PydanticBaseSettingsSource,
    ) -> tuple[PydanticBaseSettingsSource, ...]:
        sources = [init_settings, env_settings]
        path = os.environ.get("COMETS_SETTINGS_FILE")
        if path:
            sources.append(YamlConfigSettingsSource(settings_cls, yaml_file=path))
        return tuple(sources)


def load_settings(**flags: Any) -> Settings:
    """Settings from flags (None means: not given), environment, file, defaults."""
    given = {k: v for k, v in flags.items() if v is not None}
    zenoh_flags = {k: given.pop(k) for k in ("mode", "connect", "listen", "config_file", "access", "tls")
                   if k in given}
    settings = Settings(**given)
    if zenoh_flags:
        merged = settings.zenoh.model_dump(exclude_none=True) | zenoh_flags
        settings = settings.model_copy(update={"zenoh": ZenohSettings(**merged)})
    return settings
