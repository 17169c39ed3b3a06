"""The fleet router's Zenoh configuration: TLS with mutual authentication on its listener, and
access control by certificate name (README, Fleets):

- a robot publishes, declares queryables and answers only under its own ``fusewatch/<robot>/**``,
  queries ``fusewatch/*/q/**``, and may subscribe to anything of the fleet;
- a viewer (a dashboard) subscribes and queries, and publishes nothing;
- the fleet's server (``fusewatch fleet``, its own certificate) is heard as a robot named for the
  fleet is: it reads every robot and publishes and answers only under ``fusewatch/<fleet>/**``,
  where no robot may write (a robot writes under its own name only, and none is named so);
- anyone else is denied (Zenoh denies silently: a denied put is dropped, a denied query unanswered).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from service import keys

FLEET = f"{keys.ROOT}/**"
QUERIES = f"{keys.ROOT}/*/q/**"
# what a router may pass on to anyone allowed in: data, replies, and the declarations that route them
DELIVERED = ["put", "delete", "reply", "query", "declare_subscriber", "declare_queryable", "liveliness_token",
             "declare_liveliness_subscriber", "liveliness_query"]
READ = ["declare_subscriber", "declare_liveliness_subscriber", "liveliness_query"]
OWN = ["put", "delete", "declare_queryable", "reply", "liveliness_token"]


def access_control(robots: list[str], viewers: list[str], fleets: list[str] | None = None) -> dict[str, Any]:
    rules: list[dict[str, Any]] = [
        {"id": "delivered", "permission": "allow", "flows": ["egress"], "messages": DELIVERED, "key_exprs": [FLEET]},
        {"id": "read", "permission": "allow", "flows": ["ingress"], "messages": READ, "key_exprs": [FLEET]},
        {"id": "query-robots", "permission": "allow", "flows": ["ingress"], "messages": ["query"], "key_exprs": [QUERIES]},
        {"id": "query-all", "permission": "allow", "flows": ["ingress"], "messages": ["query"], "key_exprs": [FLEET]},
    ]
    subjects: list[dict[str, Any]] = []
    policies: list[dict[str, Any]] = []
    for role, names in (("robot", robots), ("fleet", fleets or [])):
        for r in names:
            rules.append({"id": f"own-{r}", "permission": "allow", "flows": ["ingress"], "messages": OWN,
                          "key_exprs": [f"{keys.ROOT}/{r}/**"]})
            subjects.append({"id": f"{role}-{r}", "cert_common_names": [r]})
            policies.append({"rules": ["delivered", "read", "query-robots", f"own-{r}"], "subjects": [f"{role}-{r}"]})
    if viewers:
        subjects.append({"id": "viewers", "cert_common_names": list(viewers)})
        policies.append({"rules": ["delivered", "read", "query-all"], "subjects": ["viewers"]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects, "policies": policies}


def router_config(certs: Path, listen: list[str], robots: list[str], viewers: list[str],
                  name: str = "router", fleets: list[str] | None = None) -> dict[str, Any]:
    """The whole router configuration (JSON, which is JSON5: `zenohd -c` reads it too)."""
    return {
        "mode": "router",
        "listen": {"endpoints": listen},
        "scouting": {"multicast": {"enabled": False}},
        "transport": {"link": {"tls": {
            "root_ca_certificate": str(certs / "ca.crt"), "listen_certificate": str(certs / f"{name}.crt"),
            "listen_private_key": str(certs / f"{name}.key"), "enable_mtls": True}}},
        "access_control": access_control(robots, viewers, fleets),
    }
