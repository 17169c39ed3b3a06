"""A fleet's certificates: one CA, and a certificate and key per robot or viewer, named by its
common name (what the router's access control matches on). Written as PEM files in one folder:

    ca.crt, ca.key            the fleet CA (keep ca.key off the robots)
    NAME.crt, NAME.key        a robot's or a viewer's; NAME is its robot name or viewer name
"""

from __future__ import annotations

import datetime as dt
import ipaddress
from pathlib import Path

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from service.errors import FusewatchError

VALID_DAYS = 3650  # robots run for years; revoke by issuing a new CA


def _name(cn: str) -> x509.Name:
    return x509.Name([x509.NameAttribute(NameOID.ORGANIZATION_NAME, "fusewatch fleet"),
                      x509.NameAttribute(NameOID.COMMON_NAME, cn)])


def _write(path: Path, data: bytes, private: bool = False) -> None:
    path.write_bytes(data)
    if private:
        path.chmod(0o600)


def _key_pem(key: ec.EllipticCurvePrivateKey) -> bytes:
    return key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8, serialization.NoEncryption())


def init_ca(folder: Path, fleet: str = "fusewatch fleet CA") -> Path:
    """Make the fleet CA in ``folder`` (refuses to overwrite one)."""
    folder.mkdir(parents=True, exist_ok=True)
    if (folder / "ca.crt").exists():
        raise FusewatchError(f"{folder / 'ca.crt'}: a CA is already there; remove it to start a new fleet")
    key = ec.generate_private_key(ec.SECP256R1())
    now = dt.datetime.now(dt.timezone.utc)
    cert = (x509.CertificateBuilder().subject_name(_name(fleet)).issuer_name(_name(fleet))
            .public_key(key.public_key()).serial_number(x509.random_serial_number())
            .not_valid_before(now - dt.timedelta(minutes=5)).not_valid_after(now + dt.timedelta(days=VALID_DAYS))
            .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
            .add_extension(x509.KeyUsage(digital_signature=True, key_cert_sign=True, crl_sign=True, content_commitment=False,
                                         key_encipherment=False, data_encipherment=False, key_agreement=False,
                                         encipher_only=False, decipher_only=False), critical=True)
            .sign(key, hashes.SHA256()))
    _write(folder / "ca.key", _key_pem(key), private=True)
    _write(folder / "ca.crt", cert.public_bytes(serialization.Encoding.PEM))
    return folder / "ca.crt"


def issue(folder: Path, name: str, hosts: list[str]) -> tuple[Path, Path]:
    """A certificate for ``name`` (its common name), valid as server and client, for ``hosts``
    (names and addresses it may be reached at, for a router or a robot that listens)."""
    try:
        ca_key = serialization.load_pem_private_key((folder / "ca.key").read_bytes(), None)
        ca = x509.load_pem_x509_certificate((folder / "ca.crt").read_bytes())
    except FileNotFoundError as exc:
        raise FusewatchError(f"{exc.filename}: no fleet CA here; make one with `fusewatch certs init --dir {folder}`") from None
    if not isinstance(ca_key, ec.EllipticCurvePrivateKey):
        raise FusewatchError(f"{folder / 'ca.key'}: not a key this tool made")
    key = ec.generate_private_key(ec.SECP256R1())
    now = dt.datetime.now(dt.timezone.utc)
    alt: list[x509.GeneralName] = []
    for h in ["localhost", "127.0.0.1", *hosts]:
        try:
            alt.append(x509.IPAddress(ipaddress.ip_address(h)))
        except ValueError:
            alt.append(x509.DNSName(h))
    cert = (x509.CertificateBuilder().subject_name(_name(name)).issuer_name(ca.subject).public_key(key.public_key())
            .serial_number(x509.random_serial_number()).not_valid_before(now - dt.timedelta(minutes=5))
            .not_valid_after(now + dt.timedelta(days=VALID_DAYS))
            .add_extension(x509.SubjectAlternativeName(alt), critical=False)
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH]),
                           critical=False)
            .sign(ca_key, hashes.SHA256()))
    crt, pem = folder / f"{name}.crt", folder / f"{name}.key"
    _write(pem, _key_pem(key), private=True)
    _write(crt, cert.public_bytes(serialization.Encoding.PEM))
    return crt, pem
