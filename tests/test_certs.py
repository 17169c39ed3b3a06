"""Fleet certificates from `fusewatch certs` carry a mutually authenticated Zenoh TLS link; a client
with no certificate, or one from another fleet's CA, gets nothing across it."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest
import zenoh

from tests.conftest import ROOT, free_port


def certs(*args: str) -> None:
    subprocess.run([sys.executable, "-m", "service.cli", "certs", *args], cwd=ROOT, check=True, capture_output=True,
                   timeout=60)


def tls_config(mode: str, folder: Path, name: str | None, endpoint: str, ca: Path | None = None) -> zenoh.Config:
    c = zenoh.Config()
    c.insert_json5("mode", json.dumps(mode))
    c.insert_json5("scouting/multicast/enabled", "false")
    tls: dict[str, object] = {"root_ca_certificate": str(ca or folder / "ca.crt"), "enable_mtls": True}
    if mode == "router":
        c.insert_json5("listen/endpoints", json.dumps([endpoint]))
        tls.update(listen_certificate=str(folder / f"{name}.crt"), listen_private_key=str(folder / f"{name}.key"))
    else:
        c.insert_json5("connect/endpoints", json.dumps([endpoint]))
        c.insert_json5("connect/timeout_ms", "2000")
        if name:
            tls.update(connect_certificate=str(folder / f"{name}.crt"), connect_private_key=str(folder / f"{name}.key"))
    c.insert_json5("transport/link/tls", json.dumps(tls))
    return c


def test_fleet_certificates_carry_a_mutual_tls_link_and_strangers_get_nothing(tmp_path) -> None:
    fleet, other = tmp_path / "fleet", tmp_path / "other"
    certs("init", "--dir", str(fleet))
    for name in ("router", "alpha", "dash"):
        certs("issue", name, "--dir", str(fleet))
    certs("init", "--dir", str(other))
    certs("issue", "alpha", "--dir", str(other))  # the same name from another CA
    assert (fleet / "alpha.key").stat().st_mode & 0o077 == 0  # keys readable by their owner only
    with pytest.raises(subprocess.CalledProcessError):
        certs("init", "--dir", str(fleet))  # a fleet's CA is never overwritten

    endpoint = f"tls/127.0.0.1:{free_port()}"
    zenoh.init_log_from_env_or("error")
    with zenoh.open(tls_config("router", fleet, "router", endpoint)):
        with zenoh.open(tls_config("client", fleet, "alpha", endpoint)) as alpha:
            alpha.declare_queryable("fusewatch/alpha/q/people", lambda q: q.reply("fusewatch/alpha/q/people", b"alpha"))
            time.sleep(0.5)
            with zenoh.open(tls_config("client", fleet, "dash", endpoint)) as dash:
                replies = [r.ok.payload.to_bytes() for r in dash.get("fusewatch/*/q/people", timeout=2) if r.ok]
                assert replies == [b"alpha"]
            for stranger in (tls_config("client", fleet, None, endpoint),  # no certificate
                             tls_config("client", other, "alpha", endpoint, ca=fleet / "ca.crt")):  # another CA's
                try:
                    s = zenoh.open(stranger)
                except zenoh.ZError:
                    continue  # refused at the handshake
                with s:
                    assert [r for r in s.get("fusewatch/*/q/people", timeout=1) if r.ok] == []
