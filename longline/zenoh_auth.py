"""Zenoh authentication and access control: credentials files, the router's dictionary, the
router's configuration (docs/security.md "Zenoh access control").

Who may do what is decided by the router (``longline router --zenoh-config FILE``): it
authenticates every session by user name and password (zenoh's ``transport/auth/usrpwd``,
a ``dictionary_file`` of ``USER:PASSWORD`` lines) and filters every message by the access
rules of its ``access_control`` section (roles ``operator``, ``observer``, ``vehicle`` in
``docker/zenoh/router.json5``). Clients (the companion, ``longline mission upload``, ``cmd``,
``monitor``) present a credentials file of one such line: ``--zenoh-credentials FILE`` or
``LONGLINE_ZENOH_CREDENTIALS=FILE``. Passwords never go on a command line.

File formats are zenoh's own: one ``USER:PASSWORD`` per line, split at the first ``:``,
blanks around both parts ignored, empty lines allowed, **no comments** (zenoh 1.10 refuses a
dictionary with a ``#`` line). The parsing here is pure; the file and socket helpers below are
thin adapters.
"""

from __future__ import annotations

import json
import os
import re
import secrets
import socket
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from longline.signing import file_mode_problem  # the one rule for a secret file: ssh's

#: the environment variable that names a client's credentials file (like --zenoh-credentials)
CREDENTIALS_ENV = "LONGLINE_ZENOH_CREDENTIALS"
#: user names: what zenoh's ACL ``usernames`` can match and a file name can carry
USER_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.@-]{0,63}$")
#: shortest password accepted (characters); ``longline zenoh-credentials`` makes 32
MIN_PASSWORD_CHARS = 16
#: passwords of the example files shipped in docker/zenoh/ start with this: the router warns
EXAMPLE_PREFIX = "EXAMPLE-"
DEFAULT_LISTEN = ["tcp/0.0.0.0:7447"]


class CredentialsError(ValueError):
    """A credentials file, dictionary or router configuration that cannot be used."""


@dataclass(frozen=True)
class Credentials:
    user: str
    password: str = field(repr=False)


# ------------------------------------------------------------------ pure parsing

def parse_line(line: str, where: str) -> Credentials:
    """One ``USER:PASSWORD`` line (zenoh's dictionary format)."""
    if ":" not in line:
        hint = " (zenoh's format allows no comments)" if line.lstrip().startswith("#") else ""
        raise CredentialsError(f"{where}: expected USER:PASSWORD{hint}")
    user, password = (x.strip() for x in line.split(":", 1))
    if not USER_RE.match(user):
        raise CredentialsError(f"{where}: user name {user!r} must be 1-64 of A-Z a-z 0-9 _ . @ - "
                               "(starting with a letter or digit)")
    if len(password) < MIN_PASSWORD_CHARS:
        raise CredentialsError(f"{where}: the password of {user!r} has {len(password)} characters, at least "
                               f"{MIN_PASSWORD_CHARS} are needed (longline zenoh-credentials makes one)")
    if any(c.isspace() for c in password):
        raise CredentialsError(f"{where}: the password of {user!r} contains white space")
    return Credentials(user, password)


def parse_credentials(text: str, source: str) -> Credentials:
    """A client's credentials file: exactly one ``USER:PASSWORD`` line."""
    lines = [(i, ln) for i, ln in enumerate(text.splitlines(), 1) if ln.strip()]
    if len(lines) != 1:
        raise CredentialsError(f"{source}: a credentials file holds exactly one USER:PASSWORD line, "
                               f"found {len(lines)}")
    i, ln = lines[0]
    return parse_line(ln, f"{source} line {i}")


def parse_dictionary(text: str, source: str) -> dict[str, str]:
    """The router's dictionary: ``USER:PASSWORD`` lines, each user once."""
    users: dict[str, str] = {}
    for i, ln in enumerate(text.splitlines(), 1):
        if not ln.strip():
            continue
        c = parse_line(ln, f"{source} line {i}")
        if c.user in users:
            raise CredentialsError(f"{source} line {i}: user {c.user!r} appears twice")
        users[c.user] = c.password
    return users


def format_dictionary(users: dict[str, str]) -> str:
    return "".join(f"{u}:{p}\n" for u, p in users.items())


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


def new_password() -> str:
    return secrets.token_urlsafe(24)  # 32 characters of A-Z a-z 0-9 - _


# ------------------------------------------------------------------ files

def _read(path: Path, what: str) -> str:
    """A secret file's text; refused if missing, not private (mode 600) or not UTF-8."""
    p = Path(path)
    try:
        why = file_mode_problem(p.stat().st_mode)
    except FileNotFoundError:
        raise CredentialsError(f"{what} {p}: no such file") from None
    except OSError as e:
        raise CredentialsError(f"{what} {p}: {e.strerror}") from None
    if why:
        raise CredentialsError(f"{what} {p} {why}")
    try:
        return p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise CredentialsError(f"{what} {p}: cannot read: {e}") from None


def load_credentials(path: Path, what: str = "--zenoh-credentials") -> Credentials:
    return parse_credentials(_read(path, what), f"{what} {path}")


def load_dictionary(path: Path, what: str = "dictionary") -> dict[str, str]:
    return parse_dictionary(_read(path, what), f"{what} {path}")


def _write_secret(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` with mode 600, atomically (a temporary file renamed)."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def issue_credentials(dictionary: Path, user: str, out: Path, replace: bool = False) -> Credentials:
    """A new random password for ``user``: its line in ``dictionary`` (created if absent) and
    its credentials file ``out``, both mode 600. Checks everything before writing anything."""
    if not USER_RE.match(user):
        raise CredentialsError(f"user name {user!r} must be 1-64 of A-Z a-z 0-9 _ . @ - "
                               "(starting with a letter or digit)")
    dictionary, out = Path(dictionary), Path(out)
    users = load_dictionary(dictionary) if dictionary.exists() else {}
    if user in users and not replace:
        raise CredentialsError(f"user {user!r} is already in {dictionary}; --replace issues a new password")
    if out.exists() and not replace:
        raise CredentialsError(f"--out {out} exists; --replace overwrites it")
    if out.exists() and not out.is_file():
        raise CredentialsError(f"--out {out} exists and is not a file")
    if out.resolve() == dictionary.resolve():
        raise CredentialsError("--out must not be the dictionary")
    for p in (dictionary, out):
        if not p.parent.is_dir():
            raise CredentialsError(f"{p.parent}: no such directory")
    cred = Credentials(user, new_password())
    users[user] = cred.password
    _write_secret(out, f"{user}:{cred.password}\n")
    _write_secret(dictionary, format_dictionary(users))
    return cred


# ------------------------------------------------------------------ zenoh configurations

def insert_credentials(cfg: Any, cred: Credentials) -> Any:
    cfg.insert_json5("transport/auth/usrpwd/user", json.dumps(cred.user))
    cfg.insert_json5("transport/auth/usrpwd/password", json.dumps(cred.password))
    return cfg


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

    from companion.bus import ZenohConfigError, check_endpoint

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


def _tcp_answers(endpoint: str, timeout_s: float = 1.0) -> bool:
    proto, _, addr = endpoint.partition("/")
    if proto not in ("tcp", "tls", "ws"):
        return False
    host, _, port = addr.rpartition(":")
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s):
            return True
    except (OSError, ValueError):
        return False


def describe_open_failure(endpoint: str | None, with_credentials: bool, error: Exception) -> str:
    """Why ``zenoh.open`` failed, in words: zenoh says only "Unable to connect"."""
    if endpoint is None:
        return f"cannot open a Zenoh session: {error}"
    if _tcp_answers(endpoint):
        who = "these credentials" if with_credentials else "a session without credentials"
        return (f"the Zenoh router at {endpoint} refused {who} (wrong user or password, or the router "
                "requires --zenoh-credentials)")
    return f"no Zenoh router answers at {endpoint}"
