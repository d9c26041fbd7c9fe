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

from longline.base.signing import file_mode_problem  # the one rule for a secret file: ssh's

#: the environment variable that names a client's credentials file (like --zenoh-credentials)
CREDENTIALS_ENV = "LONGLINE_ZENOH_CREDENTIALS"
#: user names: what zenoh's ACL ``usernames`` can match and a file name can carry
USER_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.@-]{0,63}$")
#: shortest password accepted (characters); ``longline zenoh-credentials`` makes 32
MIN_PASSWORD_CHARS = 16
#: passwords of the example files shipped in docker/zenoh/ start with this: the router warns
EXAMPLE_PREFIX = "EXAMPLE-"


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


# ------------------------------------------------------------------ client configurations (was companion/bus.py)

_ENDPOINT = re.compile(r"^(tcp|udp|tls|quic|ws|unixsock-stream)/[^\s/]+:\d{1,5}$")


class ZenohConfigError(ValueError):
    pass


def check_endpoint(endpoint: str, flag: str = "--zenoh") -> str:
    if not _ENDPOINT.match(endpoint):
        raise ZenohConfigError(f"{flag} {endpoint!r}: expected PROTOCOL/HOST:PORT, e.g. tcp/127.0.0.1:7447")
    return endpoint


#: zenoh's reconnect backoff (``connect/retry``) after a lost router (client mode) or a lost
#: configured ``connect`` endpoint (peer mode); zenoh's default, 1 s doubling to 4 s, leaves up
#: to 4 s of silence after a restarted router is back (docs/zenoh.md "Router restart")
CONNECT_RETRY = {"period_init_ms": 250, "period_max_ms": 1000, "period_increase_factor": 2}


def _with_reconnect(cfg):
    """``CONNECT_RETRY`` unless the configuration sets ``connect/retry`` itself."""
    if cfg.get_json("connect/retry") in ("null", ""):
        cfg.insert_json5("connect/retry", json.dumps(CONNECT_RETRY))
    return cfg


def zenoh_config(endpoint: str | None, config_file: Path | None, credentials: Path | None = None):
    """A ``zenoh.Config``: client of ``endpoint``, from ``config_file``, or peer mode.

    ``credentials``: a ``USER:PASSWORD`` file presented to the router, which authenticates the
    session and applies its access rules (docs/security.md). It needs ``endpoint`` or
    ``config_file``: in plain peer mode anyone on the network could reach the node directly,
    past the router's rules."""
    if credentials is None:
        return _zenoh_config(endpoint, config_file)
    if endpoint is None and config_file is None:
        raise ZenohConfigError("--zenoh-credentials needs --zenoh ENDPOINT (the router that checks them and "
                               "enforces the access rules) or --zenoh-config")
    try:
        cred = load_credentials(credentials)
    except CredentialsError as e:
        raise ZenohConfigError(str(e)) from None
    return insert_credentials(_zenoh_config(endpoint, config_file), cred)


def _zenoh_config(endpoint: str | None, config_file: Path | None):
    import zenoh

    if config_file is not None:
        if not Path(config_file).is_file():
            raise ZenohConfigError(f"--zenoh-config {config_file}: no such file")
        try:
            return _with_reconnect(zenoh.Config.from_file(str(config_file)))
        except Exception as e:  # noqa: BLE001 - zenoh raises its own error types
            raise ZenohConfigError(f"--zenoh-config {config_file}: {e}") from None
    cfg = zenoh.Config()
    if endpoint is not None:
        check_endpoint(endpoint)
        cfg.insert_json5("mode", '"client"')
        cfg.insert_json5("connect/endpoints", json.dumps([endpoint]))
    else:
        cfg.insert_json5("mode", '"peer"')
    return _with_reconnect(cfg)
