"""Who may do what on the blackboard: users, their passwords, and the router's access-control policy.

The router authenticates every client by user name and password (Zenoh's ``usrpwd``) and filters what
each may put, subscribe to, query, answer and declare, by key (Zenoh's ``access_control``, default
deny). The users are roles:

- ``uav-<name>``, one per UAV: writes only under its own ``uav/<name>/`` (telemetry, state, camera
  info, frames, acknowledgements; in simulation its ``truth/uav/<name>/``), receives only the commands
  addressed to it (``uav/<name>/cmd/*``) and the mission plan;
- ``aiip``: the project's image-processing services (stabiliser, georef, fire, tracker): read everything,
  write ``aiip/**``, ``ext/**``, gimbal commands and the tracker's acknowledgements; declare those services'
  presence and instances and their beats (``workers/aiip/<service>/*``), no other service's;
- ``plugin-<name>``, one per plug-in image service (``--plugin NAME``): read everything, write only under
  its own ``ext/<name>/``, declare only its own presence, instances and beats (a plug-in cannot pose as
  another service's instance and take its UAVs, nor write the AIIP's results);
- ``ground``: the station, its consumers, the dashboard and the operators' commands: read and query
  everything, write ``dacle/**``, ``ems/**``, ``tms/**``, ``mission/**``, ``ext/**`` and commands;
- ``store``: read everything, answer every query;
- ``world``: the simulator: ``truth/**``, the surveyed landmarks, the terrain model and the mission's origin;
- ``admin``: everything (``comets up`` itself, ``comets bb``).

Everyone may declare its own presence (``alive/<its role>/*``, and an image service's instances
``alive/<its role>/<service>/*``), watch everyone's, and report refused
input under ``errors/**``. :func:`write_access` writes the router's files (``credentials.txt``,
``access.json``) and one ``<user>.env`` per user (``COMETS_ZENOH__USER``/``PASSWORD``) into a folder;
``comets access init`` calls it and ``comets router --access DIR`` enforces it.
"""

from __future__ import annotations

import json
import os
import secrets
from importlib.metadata import entry_points
from pathlib import Path

import zenoh

from bbcs import keys

PUT = ["put", "delete"]
READ = ["declare_subscriber"]
# A rule's flow: "ingress" is what the user sends the router (its puts, declarations, queries, replies),
# "egress" what the router passes on to the user (others' puts, queries to answer, replies).
ALL = ["put", "delete", "declare_subscriber", "query", "declare_queryable", "reply", "liveliness_token",
       "declare_liveliness_subscriber", "liveliness_query"]
PRESENCE_ROLE = {"aiip": ["aiip"], "ground": ["ground", "station", "consumer"], "store": ["store"],
                 "world": ["world"]}
"""The presence roles (``alive/<role>/*``) each user may declare, but for the UAVs' own."""


def _rule(rule_id: str, flows: list[str], messages: list[str], key_exprs: list[str]) -> dict:
    return {"id": rule_id, "permission": "allow", "flows": flows, "messages": messages, "key_exprs": key_exprs}


def _writes(rule_id: str, key_exprs: list[str]) -> list[dict]:
    """Put and delete under ``key_exprs``."""
    return [_rule(rule_id, ["ingress"], PUT, key_exprs)]


def users(uavs: list[str], plugins: list[str] = ()) -> list[str]:
    return [f"uav-{uav}" for uav in uavs] + list(ROLES) + [f"plugin-{plugin}" for plugin in plugins]


ROLES = ("aiip", "ground", "store", "world", "admin")
DISTRIBUTION = "comets-z"
HOST_PRESENCE = "services"
"""The presence name of ``comets services run``'s host (``alive/aiip/services``)."""


def project_services() -> list[str]:
    """The image services this project ships (its own ``comets.services`` entry points): the ``aiip`` user's."""
    return sorted(ep.name for ep in entry_points(group="comets.services")
                  if ep.dist is not None and ep.dist.name == DISTRIBUTION)


def _services_of(user: str) -> list[str]:
    """The image services whose presence, instances and beats ``user`` may declare."""
    if user == "aiip":
        return project_services()
    return [user[len("plugin-"):]] if user.startswith("plugin-") else []


def writable(user: str, mission: str) -> list[str] | None:
    """The key expressions ``user`` may put under by the rules :func:`policy` writes (its own and the error
    reports); None for a user those rules do not know."""
    root = f"{keys.ROOT}/{mission}"
    if user == "admin":
        return [f"{root}/**"]
    if user.startswith("uav-"):
        uav = user[len("uav-"):]
        own = [f"{root}/uav/{uav}/telemetry", f"{root}/uav/{uav}/state", f"{root}/uav/{uav}/camera/**",
               f"{root}/uav/{uav}/ack", f"{root}/truth/uav/{uav}/**"]
    elif user.startswith("plugin-"):
        plugin = user[len("plugin-"):]
        own = [f"{root}/ext/{plugin}/**", f"{root}/workers/aiip/{plugin}/*"]
    elif user in ROLES:
        own = {
            "aiip": [f"{root}/aiip/**", f"{root}/ext/**", f"{root}/uav/*/cmd/gimbal", f"{root}/uav/*/ack",
                     *(f"{root}/workers/aiip/{service}/*" for service in project_services())],
            "ground": [f"{root}/dacle/**", f"{root}/ems/**", f"{root}/tms/**", f"{root}/mission/**",
                       f"{root}/ext/**", f"{root}/uav/*/cmd/**"],
            "world": [f"{root}/truth/**", f"{root}/mission/landmarks", f"{root}/mission/terrain",
                      f"{root}/mission/origin"],
            "store": [],
        }[user]
    else:
        return None
    return own + [f"{root}/errors/**"]


def may_write(user: str, mission: str, key: str) -> bool | None:
    """Whether the router lets ``user`` put under the concrete ``key`` (None: a user the rules do not know)."""
    rights = writable(user, mission)
    if rights is None:
        return None
    target = zenoh.KeyExpr(key)
    return any(zenoh.KeyExpr(expr).includes(target) for expr in rights)


def _rules_of(user: str, mission: str) -> list[dict]:
    """The allow rules of one user (ids prefixed by the user)."""
    root = f"{keys.ROOT}/{mission}"
    everything = [f"{root}/**"]
    *own, _errors = writable(user, mission)
    common = [
        _rule(f"{user}:presence-watch", ["ingress"], ["declare_liveliness_subscriber", "liveliness_query"],
              [f"{root}/alive/**"]),
        _rule(f"{user}:presence-seen", ["egress"], ["liveliness_token", "reply"], [f"{root}/alive/**"]),
        *_writes(f"{user}:report", [_errors]),
        # hear of every subscriber and queryable (their key expressions, no data): a Zenoh publisher told of
        # no subscriber sends nothing, and a subscriber's wildcard (uav/*/telemetry) is no UAV's own key
        _rule(f"{user}:hear-readers", ["egress"], ["declare_subscriber", "declare_queryable"], everything),
    ]
    if user.startswith("uav-"):
        uav = user[len("uav-"):]
        return common + [
            *_writes(f"{user}:own", own),
            _rule(f"{user}:presence", ["ingress"], ["liveliness_token"], [f"{root}/alive/agent/{uav}"]),
            _rule(f"{user}:orders", ["ingress"], READ, [f"{root}/uav/{uav}/cmd/**", f"{root}/mission/plan"]),
            _rule(f"{user}:orders-in", ["egress"], ["put"], [f"{root}/uav/{uav}/cmd/**", f"{root}/mission/plan"]),
        ]
    if user == "admin":
        return [_rule("admin:all", ["ingress", "egress"], ALL, everything)]
    if user == "aiip" or user.startswith("plugin-"):        # its services' presence and instances only
        tokens = [f"{root}/alive/aiip/{HOST_PRESENCE}"] + [f"{root}/alive/aiip/{service}{instance}"
                                                           for service in _services_of(user) for instance in ("", "/*")]
    else:
        tokens = [f"{root}/alive/{role}/{instance}" for role in PRESENCE_ROLE[user] for instance in ("*", "*/*")]
    rules = common + [_rule(f"{user}:presence", ["ingress"], ["liveliness_token"], tokens)]
    if user == "store":                              # the store keeps every mission's samples
        everything = [f"{keys.ROOT}/**"]
    reads_all = user in ("aiip", "ground", "store") or user.startswith("plugin-")
    if reads_all:
        rules.append(_rule(f"{user}:read", ["ingress"], READ, everything))
        rules.append(_rule(f"{user}:read-in", ["egress"], PUT, everything))
    if reads_all and user != "store":
        rules.append(_rule(f"{user}:ask", ["ingress"], ["query"], everything))
        rules.append(_rule(f"{user}:answers-in", ["egress"], ["reply", "declare_queryable"], everything))
    if own:
        rules.extend(_writes(f"{user}:write", own))
    if user == "store":
        rules.append(_rule("store:answer", ["ingress"], ["declare_queryable", "reply"], everything))
        rules.append(_rule("store:asked", ["egress"], ["query"], everything))
    return rules


def policy(mission: str, uavs: list[str], plugins: list[str] = ()) -> dict:
    """The router's ``access_control`` section for these UAVs and plug-ins: default deny, one subject per user."""
    rules, subjects, policies = [], [], []
    for user in users(uavs, plugins):
        own = _rules_of(user, mission)
        rules.extend(own)
        subjects.append({"id": user, "usernames": [user]})
        policies.append({"rules": [r["id"] for r in own], "subjects": [user]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects,
            "policies": policies}


def write_private(path: Path, data: str | bytes) -> None:
    """Write a secret file readable by its owner only."""
    if isinstance(data, str):
        data = data.encode()
    path.write_bytes(data)
    os.chmod(path, 0o600)


def write_access(folder: Path, mission: str, uavs: list[str], plugins: list[str] = ()) -> dict[str, str]:
    """Write ``credentials.txt`` and ``access.json`` for the router and ``<user>.env`` per user into
    ``folder`` (readable by its owner only), with a new random password per user; the passwords."""
    folder.mkdir(parents=True, exist_ok=True)
    os.chmod(folder, 0o700)
    passwords = {user: secrets.token_urlsafe(18) for user in users(uavs, plugins)}
    write_private(folder / "credentials.txt", "".join(f"{user}:{password}\n" for user, password in passwords.items()))
    write_private(folder / "access.json", json.dumps(policy(mission, uavs, plugins), indent=2) + "\n")
    for user, password in passwords.items():
        write_private(folder / f"{user}.env", f"COMETS_ZENOH__USER={user}\nCOMETS_ZENOH__PASSWORD={password}\n")
    return passwords


def read_access(folder: Path) -> tuple[Path, dict]:
    """The router's credentials file and access-control section from a folder :func:`write_access` made."""
    credentials, rules = folder / "credentials.txt", folder / "access.json"
    for path in (credentials, rules):
        if not path.is_file():
            raise FileNotFoundError(f"{path} is missing: create the folder with `comets access init --out {folder}`")
    return credentials, json.loads(rules.read_text())


def router_config(*, access: str, certs: str, listen: str, mission: str, uavs: list[str],
                  plugins: list[str] = ()) -> str:
    """A Zenoh router's whole configuration (JSON, which JSON5 readers take) enforcing users, rules and
    mutual TLS, its files named as the router will see them (``access``, ``certs``: folders)."""
    config = {
        "mode": "router",
        "listen": {"endpoints": [listen]},
        "scouting": {"multicast": {"enabled": False}},
        "transport": {
            "auth": {"usrpwd": {"dictionary_file": f"{access}/credentials.txt"}},
            "link": {"tls": {"root_ca_certificate": f"{certs}/ca.pem", "enable_mtls": True,
                             "listen_private_key": f"{certs}/router-key.pem",
                             "listen_certificate": f"{certs}/router.pem"}},
        },
        "access_control": policy(mission, uavs, plugins),
    }
    return json.dumps(config, indent=2) + "\n"
