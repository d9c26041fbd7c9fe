"""Zenoh authentication and access control, with real parts only: a ``longline router`` process
loading the shipped default security config (docker/zenoh/router.json5) with credentials issued
by ``longline zenoh-credentials``, a ``longline companion`` process authenticated as the vehicle
flying a lockstep SITL plant, command-line clients in their own processes and Zenoh sessions in
this process; no mocks.

What is covered: sessions without credentials, with a wrong password or an unknown user cannot
even connect to the router (nor can a peer on the LAN reach the companion); an operator uploads a
mission and starts it; an observer, a session with the vehicle's own credentials and a peer
without credentials trying ``start``, ``release-load``, ``abort``, ``land`` and a mission upload,
on the ground and in flight, are refused (no reply; the command line exits 1 or 3) and the
vehicle's state does not change (companion phase and mission, the plant's true load mass,
nothing released, no landing), none of those requests even reaches the companion (its request
counters), the observer's forged telemetry, queryable and presence token reach nobody; the
observer still reads the telemetry and the read-only status (``cmd status``); the operator keeps
control (``land``). Bad credentials files and router configs are refused before anything starts
(exit 2).

Numbers (printed, ``pytest -s``, never asserted): session open time with and without
authentication, time for a refused query to come back, refused attempts counted.
"""

from __future__ import annotations

import json
import os
import shutil
import socket
import statistics
import subprocess
import sys
import time
import uuid
from pathlib import Path
from typing import Any

import pytest
import yaml

from longline.tools.harness import PlantProcess, Proc, TelemetryWatcher, free_tcp_port, free_udp_port, run_longline, start_router, wait_until

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "mission" / "examples"
SHIPPED = ROOT / "docker" / "zenoh"
ENV = {k: v for k, v in os.environ.items() if k != "LONGLINE_ZENOH_CREDENTIALS"} | {
    "MAVLINK20": "1", "PYTHONUNBUFFERED": "1"}
PY = sys.executable


# ------------------------------------------------------------------------------ helpers

def cli(*args: str, env: dict | None = None, timeout: float = 60.0) -> subprocess.CompletedProcess:
    return run_longline(*args, env=env or ENV, cwd=ROOT, timeout=timeout)


def client_config(endpoint: str, user: str | None = None, password: str | None = None, mode: str = "client"):
    import zenoh

    cfg = zenoh.Config()
    cfg.insert_json5("mode", json.dumps(mode))
    cfg.insert_json5("connect/endpoints", json.dumps([endpoint]))
    if user is not None:
        cfg.insert_json5("transport/auth/usrpwd/user", json.dumps(user))
        cfg.insert_json5("transport/auth/usrpwd/password", json.dumps(password))
    return cfg


def open_as(sec: "Security", who: str):
    """A client session with the credentials file of ``who`` (through longline.base.zenoh_config.zenoh_config)."""
    import zenoh

    from longline.base.zenoh_config import zenoh_config

    return zenoh.open(zenoh_config(sec.endpoint, None, sec.cred[who]))


def secret(path: Path, text: str) -> Path:
    path.write_text(text)
    path.chmod(0o600)
    return path


class Security:
    """The shipped router config with freshly issued credentials, and a router process using it."""

    def __init__(self, d: Path):
        self.dir = d
        shutil.copy(SHIPPED / "router.json5", d / "router.json5")
        self.cred: dict[str, Path] = {}
        for user in ("operator", "observer", "vehicle"):
            self.cred[user] = d / f"{user}.cred"
            res = cli("zenoh-credentials", user, "--dictionary", str(d / "users.txt"), "--out", str(self.cred[user]),
                      "--router-config", str(d / "router.json5"))
            assert res.returncode == 0, res.stderr
            assert f"role in {d / 'router.json5'}: {user}" in res.stdout.replace("\n", " "), res.stdout
        self.users = dict(ln.split(":", 1) for ln in (d / "users.txt").read_text().split())
        self.cred["wrong-password"] = secret(d / "wrong.cred", "operator:" + "x" * 32 + "\n")
        self.cred["unknown-user"] = secret(d / "unknown.cred", "mallory:" + "y" * 32 + "\n")
        self.port = free_tcp_port()
        self.endpoint = f"tcp/127.0.0.1:{self.port}"
        self.router = start_router(d, self.endpoint, d / "router.json5", env=ENV)


@pytest.fixture(scope="module")
def sec(tmp_path_factory):
    s = Security(tmp_path_factory.mktemp("zenoh-security"))
    try:
        yield s
    finally:
        s.router.stop()


# ------------------------------------------------------------------------------ 1. authentication

def test_the_router_refuses_sessions_without_valid_credentials(sec):
    import zenoh

    from longline.tools.router import router_setup

    log = " ".join(sec.router.text().split())
    assert "user/password (3 users)" in log and "access control on (default deny" in log, log
    assert "EXAMPLE" not in log, "freshly issued passwords: no warning about the shipped examples"
    for f in ("users.txt", "operator.cred", "observer.cred", "vehicle.cred"):
        assert (sec.dir / f).stat().st_mode & 0o777 == 0o600, f

    refused = {"no credentials": (None, None), "wrong password": ("operator", "x" * 32),
               "unknown user": ("mallory", "y" * 32), "empty password": ("operator", "")}
    for what, (user, pw) in refused.items():
        with pytest.raises(zenoh.ZError):
            zenoh.open(client_config(sec.endpoint, user, pw)).close()
            raise AssertionError(f"{what}: the router accepted the session")
    # a peer (multicast scouting on, the router as its connect endpoint) opens, since peer mode
    # needs nobody, but the router refuses its link: it reaches no router
    with zenoh.open(client_config(sec.endpoint, mode="peer")) as peer:
        time.sleep(1.0)
        assert not any(str(ln.dst) == sec.endpoint for ln in peer.info.links()), list(peer.info.links())

    # the command line says why and exits 3 (nothing reachable), the password never printed
    for who, phrase in (("none", "refused a session without credentials"),
                        ("wrong-password", "refused these credentials"),
                        ("unknown-user", "refused these credentials")):
        args = ["cmd", "status", "--vehicle", "nobody", "--zenoh", sec.endpoint, "--timeout-s", "3"]
        res = cli(*args) if who == "none" else cli(*args, "--zenoh-credentials", str(sec.cred[who]))
        assert res.returncode == 3, (who, res.returncode, res.stdout, res.stderr)
        assert phrase in " ".join(res.stderr.split()), (who, res.stderr)
        assert "x" * 16 not in res.stderr and "y" * 16 not in res.stderr

    # numbers: session open time, authenticated (this router) vs an open router in process
    plain_ep = f"tcp/127.0.0.1:{free_tcp_port()}"
    rs = router_setup(None, [plain_ep])
    rs.config.insert_json5("scouting/multicast/enabled", "false")
    with zenoh.open(rs.config):
        def open_times(ep: str, user: str | None, n: int = 20) -> list[float]:
            out = []
            for _ in range(n):
                t0 = time.perf_counter()
                s = zenoh.open(client_config(ep, user, sec.users.get(user or "")))
                out.append(time.perf_counter() - t0)
                s.close()
            return out

        auth = open_times(sec.endpoint, "observer")
        plain = open_times(plain_ep, None)
    t0 = time.perf_counter()
    with pytest.raises(zenoh.ZError):
        zenoh.open(client_config(sec.endpoint, "operator", "x" * 32))
    t_refuse = time.perf_counter() - t0
    print(f"\nclient session open, median of 20: with user/password {statistics.median(auth) * 1e3:.2f} ms "
          f"(max {max(auth) * 1e3:.2f}), without authentication {statistics.median(plain) * 1e3:.2f} ms "
          f"(max {max(plain) * 1e3:.2f}); a wrong password refused in {t_refuse * 1e3:.2f} ms")


# ------------------------------------------------------------------------------ 2. access control

def _mission(tmp: Path, name: str, beta2: float) -> Path:
    """paper-mass without its mass event (the true mass may only change if someone releases)
    and with a slower cruise (the flight outlasts the test's attempts)."""
    d = yaml.safe_load((EXAMPLES / "paper-mass.yaml").read_text())
    d.update(name=name, events=[], betas={"beta2": beta2})
    p = tmp / f"{name}.yaml"
    p.write_text(yaml.safe_dump(d))
    return p


def _get(s: Any, key: str, payload: str, timeout: float = 10.0) -> tuple[list[dict], float]:
    t0 = time.perf_counter()
    replies = [json.loads(r.ok.payload.to_string()) if r.ok is not None else {"err": r.err.payload.to_string()}
               for r in s.get(key, payload=payload, timeout=timeout)]
    return replies, time.perf_counter() - t0


def test_operator_commands_while_rogue_sessions_are_refused_and_change_nothing(sec, tmp_path):
    import zenoh

    vehicle = f"acl-{uuid.uuid4().hex[:8]}"
    cmd_key, mission_key = f"longline/{vehicle}/cmd", f"longline/{vehicle}/mission"
    good = _mission(tmp_path, "acl-flight", 0.15)
    rogue_mission = _mission(tmp_path, "rogue-mission", 0.45)
    from companion.node.main import plant_config_for
    from mission.schema import load_mission

    cfg = tmp_path / "plant-config.json"
    cfg.write_text(json.dumps(plant_config_for(load_mission(good))))
    udp = free_udp_port()
    plant = PlantProcess(tmp_path, "lockstep", ["--config", str(cfg)], port=udp)
    comp = Proc.longline("companion", ["companion", "--mavlink", f"udpout://127.0.0.1:{udp}", "--vehicle", vehicle,
                                       "--zenoh", sec.endpoint, "--zenoh-credentials", str(sec.cred["vehicle"])],
                         tmp_path / "companion.log", env=ENV)
    sessions: list[Any] = []
    entities: list[Any] = []  # watchers, the observer's forged queryable and token

    def diag() -> str:
        return (f"--- companion:\n{comp.text()[-3000:]}\n--- plant:\n{plant.log_text()[-2000:]}\n"
                f"--- router:\n{sec.router.text()[-1500:]}")

    # the allowed requests (the operator's, and the observer's read-only status): the only ones that may arrive
    ops = {"mission": 0, "cmd": 0, "status": 0}

    def op_status() -> dict:
        ops["cmd"] += 1
        replies, _ = _get(op, cmd_key, '{"cmd": "status"}')
        assert len(replies) == 1 and replies[0]["ok"], replies
        return replies[0]

    def op_cli(*args: str, env: dict | None = None) -> str:
        creds = () if env else ("--zenoh-credentials", str(sec.cred["operator"]))
        res = cli(*args, "--vehicle", vehicle, "--zenoh", sec.endpoint, *creds, env=env)
        assert res.returncode == 0 and res.stdout.startswith("ok: "), (res.returncode, res.stdout, res.stderr, diag())
        return res.stdout

    try:
        op = open_as(sec, "operator")
        obs = open_as(sec, "observer")
        forger = open_as(sec, "observer")  # its own session: a session's own queries reach its queryables
        veh = open_as(sec, "vehicle")  # a stolen companion credential
        peer = zenoh.open(client_config(sec.endpoint, mode="peer"))  # a peer on the LAN, no credentials
        sessions += [op, obs, forger, veh, peer]
        op_w, obs_w = TelemetryWatcher(op, vehicle), TelemetryWatcher(obs, vehicle)
        entities += [op_w, obs_w]
        wait_until(lambda: "zenoh node up" in comp.text() or comp.p.poll() is not None, 180,
                   "the companion's Zenoh node", diag)
        wait_until(lambda: any(r.ok is not None for r in obs.liveliness().get(f"longline/{vehicle}/alive", timeout=1)),
                   30, "the observer to see the vehicle alive", diag)
        wait_until(lambda: "phase=idle" in op_status()["message"], 180, "the companion to connect", diag, period=0.3)

        # ---- the observer's forgeries: a queryable on cmd, telemetry, a presence token
        hijacked: list[str] = []
        fake_q = forger.declare_queryable(cmd_key, lambda q: (hijacked.append(str(q.key_expr)), q.reply(
            q.key_expr, '{"ok": true, "message": "hijacked"}')))
        fake_token = forger.liveliness().declare_token(f"longline/{vehicle}-fake/alive")
        forger.put(f"longline/{vehicle}/telemetry/state", json.dumps({"schema": "longline.state/1", "phase": "hijacked"}))
        entities += [fake_q, fake_token]

        ops["mission"] += 1
        assert "mission 'acl-flight' accepted" in op_cli("mission", "upload", str(good))
        assert "phase=idle mission=acl-flight" in op_status()["message"]

        # ---- rogues on the ground: every command and a mission upload
        attempts: list[tuple[str, str, str, int, float]] = []  # (who, what, key, replies, seconds)
        payloads = {"start": '{"cmd": "start"}', "release-load": '{"cmd": "release-load", "amount_kg": 0.02}',
                    "abort": '{"cmd": "abort"}', "land": '{"cmd": "land"}'}

        def rogue_round(phase: str) -> None:
            for who, s in (("observer", obs), ("vehicle credentials", veh), ("peer without credentials", peer)):
                for what, body in payloads.items():
                    replies, dt = _get(s, cmd_key, body)
                    attempts.append((who, f"{phase} {what}", cmd_key, len(replies), dt))
                replies, dt = _get(s, mission_key, load_mission(rogue_mission).model_dump_json(by_alias=True))
                attempts.append((who, f"{phase} mission upload", mission_key, len(replies), dt))
                # wildcards: a rule on longline/*/cmd does not allow a query on a superset
                replies, dt = _get(s, f"longline/{vehicle}/*", payloads["start"])
                attempts.append((who, f"{phase} wildcard query", f"longline/{vehicle}/*", len(replies), dt))
            for who in ("wrong-password", "unknown-user"):
                for what in (*payloads, "mission upload"):
                    try:
                        open_as(sec, who).close()
                        attempts.append((who, f"{phase} {what}", "session", 1, 0.0))
                    except zenoh.ZError:
                        attempts.append((who, f"{phase} {what}", "session", 0, 0.0))

        rogue_round("ground")
        # ... and from the command line, in their own processes
        # (the vehicle's credentials do not even show it the vehicle's presence: exit 3, no companion,
        # after --timeout-s; a dropped query is told from a timeout by ending before half of it)
        for who, args, code in (("observer", ("cmd", "start"), 1), ("observer", ("mission", "upload", str(rogue_mission)), 1),
                                ("vehicle", ("cmd", "start"), 3), ("wrong-password", ("cmd", "start"), 3)):
            res = cli(*args, "--vehicle", vehicle, "--zenoh", sec.endpoint, "--zenoh-credentials", str(sec.cred[who]),
                      "--timeout-s", "3" if who == "vehicle" else "20")
            attempts.append((f"{who} (cli)", f"ground {args[-1] if args[0] == 'cmd' else 'mission upload'}", "cli",
                             0 if res.returncode == code else 1, 0.0))
            assert res.returncode == code, (who, args, res.returncode, res.stdout, res.stderr)
            if code == 1:
                assert "refused" in res.stderr and "access control" in " ".join(res.stderr.split()), res.stderr
        # the observer may ask the read-only status (telemetry/status), from the command line too
        ops["status"] += 1
        res = cli("cmd", "status", "--vehicle", vehicle, "--zenoh", sec.endpoint,
                  "--zenoh-credentials", str(sec.cred["observer"]))
        assert res.returncode == 0 and "phase=idle mission=acl-flight" in res.stdout, (res.stdout, res.stderr)
        st = op_status()
        assert "phase=idle mission=acl-flight" in st["message"], st
        assert st["zenoh_requests"] == ops, (st, ops)
        assert hijacked == [], "the observer's queryable received the operator's query"

        # ---- the operator starts (credentials from the environment this time)
        ops["cmd"] += 1
        assert "start accepted" in op_cli("cmd", "start", env=ENV | {"LONGLINE_ZENOH_CREDENTIALS": str(sec.cred["operator"])})
        wait_until(lambda: (s := obs_w.last()) is not None and s.get("phase") == "flying" and (s.get("t_s") or 0) > 2.0,
                   120, "the vehicle to fly", diag, period=0.1)
        m_true = obs_w.last()["mass_true_kg"]
        assert m_true == pytest.approx(0.085)

        # ---- rogues in flight
        rogue_round("flying")
        time.sleep(1.0)
        s_after = obs_w.last()
        st = op_status()
        assert s_after["phase"] == "flying" and "phase=flying mission=acl-flight" in st["message"], (s_after, st)
        assert st["zenoh_requests"] == ops, (st, ops)

        # ---- the operator keeps control
        ops["cmd"] += 1
        assert "land accepted" in op_cli("cmd", "land")
        wait_until(lambda: obs_w.last()["phase"] == "landing", 30, "the landing", diag)
        st = op_status()
        assert st["zenoh_requests"] == ops, (st, ops)

        # ---- what the rogues changed: nothing
        reached = [a for a in attempts if a[3] != 0]
        assert reached == [], reached
        flying = [s for s in obs_w.states if s.get("phase") in ("starting", "flying")]
        assert flying and all(s["mass_true_kg"] == pytest.approx(m_true) for s in flying if s.get("mass_true_kg"))
        seq = [s["phase"] for s in obs_w.states]
        first_landing = seq.index("landing")
        assert set(seq[:first_landing]) <= {"connecting", "idle", "starting", "flying"}, sorted(set(seq))
        assert all(s.get("mission") in (None, "acl-flight") for s in obs_w.states)
        texts = obs_w.texts()
        assert not any("release" in t or "abort" in t or "rogue" in t for t in texts), texts
        assert sum("land command" in t for t in texts) == 1, texts
        assert "released" not in plant.log_text(), plant.log_text()[-2000:]
        assert "hijacked" not in json.dumps(op_w.states) and "hijacked" not in json.dumps(obs_w.states)
        assert not any(r.ok is not None for r in op.liveliness().get(f"longline/{vehicle}-fake/alive", timeout=1))
        # the observer read the telemetry all along, as the operator did
        assert len(obs_w.states) > 50 and any("mission 'acl-flight' accepted" in t for t in texts)
        assert abs(len(op_w.states) - len(obs_w.states)) <= 0.1 * len(obs_w.states) + 5

        dts = sorted(a[4] for a in attempts if a[2] not in ("session", "cli"))
        print(f"\n{len(attempts)} rogue attempts ({sum(1 for a in attempts if a[2] == 'session')} refused at the "
              f"session, {len(dts)} queries dropped by the router's ACL, "
              f"{sum(1 for a in attempts if a[2] == 'cli')} command lines refused), {len(reached)} reached the "
              f"companion; a dropped query returned in median {statistics.median(dts) * 1e3:.2f} ms "
              f"(max {dts[-1] * 1e3:.1f} ms); companion requests {st['zenoh_requests']} = the allowed ones {ops}; "
              f"observer received {len(obs_w.states)} state samples")
    finally:
        for e in entities:
            try:
                e.close() if isinstance(e, TelemetryWatcher) else e.undeclare()
            except Exception:  # noqa: BLE001
                pass
        for s in sessions:
            s.close()
        comp.stop(30)
        plant.stop()


# ------------------------------------------------------------------------------ 3. bad input

def test_bad_credentials_and_router_configs_are_refused_before_anything_starts(tmp_path):
    from typer.testing import CliRunner

    from longline.cli.app import app
    from longline.base.zenoh_config import CredentialsError, issue_credentials, parse_credentials, parse_dictionary
    from longline.tools.router import router_setup

    good = "operator:" + "p" * 20
    assert parse_credentials(f"\n{good}\n", "f").user == "operator"
    assert "pppp" not in repr(parse_credentials(good, "f")), "the password stays out of reprs"
    for text, phrase in ((f"{good}\n{good}", "exactly one"), ("", "exactly one"), ("# c\n" + good, "exactly one"),
                         ("operator", "USER:PASSWORD"), ("operator:short", "at least 16"),
                         ("bad user:" + "p" * 20, "user name"), ("op:" + "p" * 10 + " " + "p" * 10, "white space")):
        with pytest.raises(CredentialsError, match=phrase):
            parse_credentials(text, "f")
    with pytest.raises(CredentialsError, match="no comments"):
        parse_dictionary("# a comment\n" + good, "d")
    with pytest.raises(CredentialsError, match="appears twice"):
        parse_dictionary(f"{good}\n{good}\n", "d")

    # issuing: mode 600, no overwrite without --replace, --replace changes the password only
    d, o = tmp_path / "users.txt", tmp_path / "op.cred"
    c1 = issue_credentials(d, "operator", o)
    assert d.stat().st_mode & 0o777 == 0o600 and o.stat().st_mode & 0o777 == 0o600
    with pytest.raises(CredentialsError, match="already in"):
        issue_credentials(d, "operator", tmp_path / "other.cred")
    assert not (tmp_path / "other.cred").exists()
    c2 = issue_credentials(d, "operator", o, replace=True)
    assert c1.password != c2.password and parse_dictionary(d.read_text(), "d") == {"operator": c2.password}
    assert parse_credentials(o.read_text(), "o") == c2

    runner = CliRunner()

    def run(*args: str):
        return runner.invoke(app, list(args), env={"LONGLINE_ZENOH_CREDENTIALS": None})

    bad = secret(tmp_path / "bad.cred", "operator:short\n")
    loose = tmp_path / "loose.cred"
    loose.write_text(o.read_text())
    loose.chmod(0o644)
    for args, phrase in (
            (["cmd", "status", "--zenoh-credentials", str(o)], "needs --zenoh"),
            (["cmd", "status", "--zenoh", "tcp/127.0.0.1:9", "--zenoh-credentials", str(tmp_path / "nope")], "no such file"),
            (["cmd", "status", "--zenoh", "tcp/127.0.0.1:9", "--zenoh-credentials", str(bad)], "at least 16"),
            (["monitor", "--zenoh", "tcp/127.0.0.1:9", "--zenoh-credentials", str(bad)], "at least 16"),
            (["cmd", "status", "--zenoh", "tcp/127.0.0.1:9", "--zenoh-credentials", str(loose)], "chmod 600"),
            (["companion", "--zenoh", "tcp/127.0.0.1:9", "--zenoh-credentials", str(bad)], "at least 16"),
            (["zenoh-credentials", "bad user", "--dictionary", str(d), "--out", str(tmp_path / "x.cred")], "user name"),
            (["zenoh-credentials", "operator", "--dictionary", str(d), "--out", str(tmp_path / "y.cred")], "already in")):
        res = run(*args)
        assert res.exit_code == 2, (args, res.exit_code, res.output)
        assert phrase in " ".join(res.output.split()), (args, res.output)

    # router configs: each mistake named, nothing listens
    def router_cfg(name: str, text: str) -> Path:
        p = tmp_path / name
        p.write_text(text)
        return p

    shipped = (SHIPPED / "router.json5").read_text()
    port = free_tcp_port()
    cases = {
        "missing dictionary": (router_cfg("r1.json5", shipped.replace('"users.txt"', '"absent.txt"')), "no such file"),
        "comment in dictionary": (router_cfg("r2.json5", shipped.replace('"users.txt"', '"d2.txt"')), "no comments"),
        "peer mode": (router_cfg("r3.json5", shipped.replace('mode: "router"', 'mode: "peer"')), "a router needs"),
        "acl without dictionary": (router_cfg("r4.json5", shipped.replace('dictionary_file: "users.txt",', "")),
                                   "nobody could authenticate"),
        "not json5": (router_cfg("r5.json5", "{ mode: "), "--zenoh-config"),
        "absent file": (tmp_path / "none.json5", "no such file"),
    }
    secret(tmp_path / "d2.txt", "# users\n" + good + "\n")
    secret(tmp_path / "d3.txt", good + "\n").chmod(0o640)
    cases["dictionary readable by the group"] = (router_cfg("r6.json5", shipped.replace('"users.txt"', '"d3.txt"')),
                                                 "chmod 600")
    for what, (path, phrase) in cases.items():
        res = run("router", "--zenoh-config", str(path), "--listen", f"tcp/127.0.0.1:{port}")
        assert res.exit_code == 2, (what, res.exit_code, res.output)
        assert phrase in " ".join(res.output.split()), (what, res.output)
        with socket.socket() as s:
            assert s.connect_ex(("127.0.0.1", port)) != 0, f"{what}: something listens"
    # the shipped files (a git checkout makes them mode 644: copied, made private): consistent,
    # with a warning about their public EXAMPLE passwords
    ship = tmp_path / "shipped"
    shutil.copytree(SHIPPED, ship)
    for f in ship.iterdir():
        f.chmod(0o600)
    rs = router_setup(ship / "router.json5", [f"tcp/127.0.0.1:{port}"])
    assert rs.users == ["observer", "operator", "vehicle"]
    assert [w for w in rs.warnings if "EXAMPLE" in w] and len(rs.warnings) == 1, rs.warnings
    for user in rs.users:
        assert parse_credentials((ship / f"{user}.cred").read_text(), user).user == user


pytestmark = pytest.mark.slow  # flies processes (tests/conftest.py: the quick subset is -m "not slow")
