"""A development certificate authority and its certificates, for mutual TLS between hosts.

:func:`make_certificates` writes, into a folder: ``ca.pem`` (the authority: every process trusts it),
``ca-key.pem`` (kept by whoever signs), and for each name a ``<name>.pem``/``<name>-key.pem`` pair
signed by it. A router's certificate holds the host names and addresses clients reach it by (a client
checks them); a client's certificate is how the router knows it (its common name). ECDSA P-256,
valid ``days`` days. For the field, use your organisation's authority instead: the files are the same.
"""

from __future__ import annotations

import datetime as dt
import ipaddress
from pathlib import Path

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from bbcs.access import write_private


def _key_pem(key: ec.EllipticCurvePrivateKey) -> bytes:
    return key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                             serialization.NoEncryption())


def _name(common_name: str) -> x509.Name:
    return x509.Name([x509.NameAttribute(NameOID.ORGANIZATION_NAME, "COMETS-Z development"),
                      x509.NameAttribute(NameOID.COMMON_NAME, common_name)])


def _alt_names(hosts: list[str]) -> list[x509.GeneralName]:
    names: list[x509.GeneralName] = []
    for host in hosts:
        try:
            names.append(x509.IPAddress(ipaddress.ip_address(host)))
        except ValueError:
            names.append(x509.DNSName(host))
    return names


def make_certificates(folder: Path, *, routers: dict[str, list[str]], clients: list[str],
                      days: int = 365) -> list[Path]:
    """Write the authority and a certificate per router (name: hosts it is reached by) and per client.
    An authority already in ``folder`` is reused, so certificates can be added later. The files written."""
    folder.mkdir(parents=True, exist_ok=True)
    now = dt.datetime.now(dt.timezone.utc)
    ca_path, ca_key_path = folder / "ca.pem", folder / "ca-key.pem"
    written = []
    if ca_path.exists() and ca_key_path.exists():
        ca = x509.load_pem_x509_certificate(ca_path.read_bytes())
        ca_key = serialization.load_pem_private_key(ca_key_path.read_bytes(), password=None)
    else:
        ca_key = ec.generate_private_key(ec.SECP256R1())
        ca = (x509.CertificateBuilder().subject_name(_name("COMETS-Z development CA"))
              .issuer_name(_name("COMETS-Z development CA")).public_key(ca_key.public_key())
              .serial_number(x509.random_serial_number()).not_valid_before(now - dt.timedelta(minutes=5))
              .not_valid_after(now + dt.timedelta(days=days))
              .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
              .add_extension(x509.KeyUsage(digital_signature=True, key_cert_sign=True, crl_sign=True,
                                           content_commitment=False, key_encipherment=False,
                                           data_encipherment=False, key_agreement=False, encipher_only=False,
                                           decipher_only=False), critical=True)
              .sign(ca_key, hashes.SHA256()))
        write_private(ca_key_path, _key_pem(ca_key))
        ca_path.write_bytes(ca.public_bytes(serialization.Encoding.PEM))
        written += [ca_path, ca_key_path]
    wanted = [(name, hosts, [ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH])
              for name, hosts in routers.items()] + \
             [(name, [], [ExtendedKeyUsageOID.CLIENT_AUTH]) for name in clients]
    for name, hosts, usage in wanted:
        key = ec.generate_private_key(ec.SECP256R1())
        builder = (x509.CertificateBuilder().subject_name(_name(name)).issuer_name(ca.subject)
                   .public_key(key.public_key()).serial_number(x509.random_serial_number())
                   .not_valid_before(now - dt.timedelta(minutes=5)).not_valid_after(now + dt.timedelta(days=days))
                   .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
                   .add_extension(x509.ExtendedKeyUsage(usage), critical=False))
        if hosts:
            builder = builder.add_extension(x509.SubjectAlternativeName(_alt_names(hosts)), critical=False)
        certificate = builder.sign(ca_key, hashes.SHA256())
        write_private(folder / f"{name}-key.pem", _key_pem(key))
        (folder / f"{name}.pem").write_bytes(certificate.public_bytes(serialization.Encoding.PEM))
        written += [folder / f"{name}.pem", folder / f"{name}-key.pem"]
    return written
