"""The Zenoh router's configuration: its access rules checked against its dictionary, and the
``zenoh.Config`` that ``longline router`` opens (docs/security.md "Zenoh access control").
Credentials files and client configurations are the foundation's (``longline.base.zenoh_config``)."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from longline.base.zenoh_config import (EXAMPLE_PREFIX, CredentialsError, ZenohConfigError, check_endpoint,
                                        load_dictionary)


DEFAULT_LISTEN = ["tcp/0.0.0.0:7447"]


def acl_roles(acl: dict[str, Any] | None) -> dict[str, list[str]]:
    """``{subject id: usernames}`` of an ``access_control`` section (``[]``: any user)."""
    if not acl:
        return {}
    return {str(s.get("id")): list(s.get("usernames") or []) for s in acl.get("subjects") or []}


def check_router_security(acl: dict[str, Any] | None, users: dict[str, str] | None) -> list[str]:
    """Warnings about a router's access rules against its dictionary (``[]``: consistent).

    Raises ``CredentialsError`` for a combination that cannot work: access rules naming users
    without a dictionary to authenticate them."""
    warnings: list[str] = []
    enabled = bool(acl and acl.get("enabled"))
    roles = acl_roles(acl) if enabled else {}
    named = {u for names in roles.values() for u in names}
    if enabled and named and users is None:
        raise CredentialsError("access_control names users (" + ", ".join(sorted(named)) + ") but "
                               "transport/auth/usrpwd/dictionary_file is not set: nobody could authenticate")
    if users is not None and not enabled:
        warnings.append("authentication without access control: every authenticated user may command "
                        "every vehicle (enable access_control)")
    if enabled and users is not None:
        for u in sorted(named - set(users)):
            warnings.append(f"access_control names user {u!r}, who is not in the dictionary")
        if acl.get("default_permission", "deny") == "deny" and all(roles.values()):
            for u in sorted(set(users) - named):
                warnings.append(f"user {u!r} has no role in access_control: all of its messages are denied")
    if enabled and acl.get("default_permission") == "allow":
        warnings.append("access_control default_permission is allow: what no rule names is allowed")
    if users is not None:
        example = sorted(u for u, p in users.items() if p.startswith(EXAMPLE_PREFIX))
        if example:
            warnings.append("the dictionary holds the EXAMPLE passwords shipped with longline for "
                            + ", ".join(example) + ": replace them (longline zenoh-credentials USER --replace)")
    return warnings


def _get(cfg: Any, key: str) -> Any:
    text = cfg.get_json(key)
    return None if text in (None, "") else json.loads(text)


@dataclass(frozen=True)
class RouterSetup:
    config: Any  # zenoh.Config
    listen: list[str]
    acl: dict[str, Any] | None
    users: list[str] | None  # names in the dictionary; None: no authentication
    warnings: list[str]

    def describe(self) -> str:
        auth = "no authentication" if self.users is None else f"user/password ({len(self.users)} users)"
        if self.acl and self.acl.get("enabled"):
            roles = "; ".join(f"{k}: {', '.join(v) or 'anyone'}" for k, v in acl_roles(self.acl).items())
            acl = (f"access control on (default {self.acl.get('default_permission', 'deny')}, "
                   f"{len(self.acl.get('rules') or [])} rules; {roles})")
        else:
            acl = "no access control"
        return f"{auth}, {acl}"


def router_setup(config_file: Path | None, listen: list[str] | None) -> RouterSetup:
    """The router's ``zenoh.Config``: ``config_file`` (JSON5; its relative ``dictionary_file``
    is resolved against the file's folder) in router mode, listening on ``listen`` if given,
    else on the file's endpoints, else on ``DEFAULT_LISTEN``. Everything is checked here, so
    that a bad file is an error before anything listens."""
    import zenoh

    for ep in listen or []:
        check_endpoint(ep, "--listen")
    if config_file is None:
        cfg = zenoh.Config()
        acl, users, warnings = None, None, []
    else:
        config_file = Path(config_file)
        if not config_file.is_file():
            raise ZenohConfigError(f"--zenoh-config {config_file}: no such file")
        try:
            cfg = zenoh.Config.from_file(str(config_file))
        except Exception as e:  # noqa: BLE001 - zenoh's own error types
            raise ZenohConfigError(f"--zenoh-config {config_file}: {e}") from None
        mode = _get(cfg, "mode")
        if mode not in (None, "router"):
            raise ZenohConfigError(f"--zenoh-config {config_file}: mode is {mode!r}; a router needs \"router\"")
        users = None
        dict_file = _get(cfg, "transport/auth/usrpwd/dictionary_file")
        if dict_file:
            p = Path(dict_file)
            if not p.is_absolute():
                p = (config_file.parent / p).resolve()
            try:
                users = load_dictionary(p, "dictionary_file")
            except CredentialsError as e:
                raise ZenohConfigError(f"--zenoh-config {config_file}: {e}") from None
            cfg.insert_json5("transport/auth/usrpwd/dictionary_file", json.dumps(str(p)))
        acl = _get(cfg, "access_control")
        try:
            warnings = check_router_security(acl, users)
        except CredentialsError as e:
            raise ZenohConfigError(f"--zenoh-config {config_file}: {e}") from None
    cfg.insert_json5("mode", '"router"')
    configured = _get(cfg, "listen/endpoints")
    if listen:
        eps = list(listen)
    elif isinstance(configured, list) and configured:
        eps = [check_endpoint(str(e), "listen/endpoints") for e in configured]
    else:
        eps = list(DEFAULT_LISTEN)
    cfg.insert_json5("listen/endpoints", json.dumps(eps))
    return RouterSetup(cfg, eps, acl, None if users is None else sorted(users), warnings)
