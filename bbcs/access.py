"""Who may do what on the blackboard: users, their passwords, and the router's access-control policy.

The router authenticates every client by user name and password (Zenoh's ``usrpwd``) and filters what
each may put, subscribe to, query, answer and declare, by key (Zenoh's ``access_control``, default
deny). The users are roles:

- ``uav-<name>``, one per UAV: writes only under its own ``uav/<name>/`` (telemetry, state, camera
  info, frames, acknowledgements; in simulation its ``truth/uav/<name>/``), receives only the commands
  addressed to it (``uav/<name>/cmd/*``) and the mission plan;
- ``aiip``: the image-processing services and their plug-ins: read everything, write ``aiip/**``,
  ``ext/**``, gimbal commands and the tracker's acknowledgements;
- ``ground``: the station, its consumers, the dashboard and the operators' commands: read and query
  everything, write ``dacle/**``, ``ems/**``, ``tms/**``, ``mission/**``, ``ext/**`` and commands;
- ``store``: read everything, answer every query;
- ``world``: the simulator: ``truth/**``, the surveyed landmarks, the terrain model and the mission's origin;
- ``admin``: everything (``comets up`` itself, ``comets bb``).

Everyone may declare its own presence (``alive/<its role>/*``, and an image service's instances
``alive/<its role>/*/*``), watch everyone's, and report refused
input under ``errors/**``. :func:`write_access` writes the router's files (``credentials.txt``,
``access.json``) and one ``<user>.env`` per user (``COMETS_ZENOH__USER``/``PASSWORD``) into a folder;
``comets access init`` calls it and ``comets router --access DIR`` enforces it.
"""

from __future__ import annotations

import json
import os
import secrets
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


def users(uavs: list[str]) -> list[str]:
    return [f"uav-{uav}" for uav in uavs] + list(ROLES)


ROLES = ("aiip", "ground", "store", "world", "admin")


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
    elif user in ROLES:
        own = {
            "aiip": [f"{root}/aiip/**", f"{root}/ext/**", f"{root}/uav/*/cmd/gimbal", f"{root}/uav/*/ack"],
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
    rules = common + [
        _rule(f"{user}:presence", ["ingress"], ["liveliness_token"],
              [f"{root}/alive/{role}/{instance}" for role in PRESENCE_ROLE[user] for instance in ("*", "*/*")]),
    ]
    if user == "store":                              # the store keeps every mission's samples
        everything = [f"{keys.ROOT}/**"]
    if user in ("aiip", "ground", "store"):
        rules.append(_rule(f"{user}:read", ["ingress"], READ, everything))
        rules.append(_rule(f"{user}:read-in", ["egress"], PUT, everything))
    if user in ("aiip", "ground"):
        rules.append(_rule(f"{user}:ask", ["ingress"], ["query"], everything))
        rules.append(_rule(f"{user}:answers-in", ["egress"], ["reply", "declare_queryable"], everything))
    if own:
        rules.extend(_writes(f"{user}:write", own))
    if user == "store":
        rules.append(_rule("store:answer", ["ingress"], ["declare_queryable", "reply"], everything))
        rules.append(_rule("store:asked", ["egress"], ["query"], everything))
    return rules


def policy(mission: str, uavs: list[str]) -> dict:
    """The router's ``access_control`` section for these UAVs: default deny, one subject per user."""
    rules, subjects, policies = [], [], []
    for user in users(uavs):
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


def write_access(folder: Path, mission: str, uavs: list[str]) -> dict[str, str]:
    """Write ``credentials.txt`` and ``access.json`` for the router and ``<user>.env`` per user into
    ``folder`` (readable by its owner only), with a new random password per user; the passwords."""
    folder.mkdir(parents=True, exist_ok=True)
    os.chmod(folder, 0o700)
    passwords = {user: secrets.token_urlsafe(18) for user in users(uavs)}
    write_private(folder / "credentials.txt", "".join(f"{user}:{password}\n" for user, password in passwords.items()))
    write_private(folder / "access.json", json.dumps(policy(mission, uavs), indent=2) + "\n")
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


def router_config(*, access: str, certs: str, listen: str, mission: str, uavs: list[str]) -> str:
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
        "access_control": policy(mission, uavs),
    }
    return json.dumps(config, indent=2) + "\n"
