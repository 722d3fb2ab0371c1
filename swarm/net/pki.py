"""A private certificate authority for one formation's mutual TLS (``swarm secrets --tls``).

ECDSA P-256 keys, PEM files. The CA signs one server certificate for the router (its host
names and addresses as subject alternative names, ``serverAuth``; a mesh router's also
``clientAuth``, as it connects to the others) and one certificate per client
(the client's name as common name, which the router's access control matches, ``clientAuth``:
Zenoh refuses client certificates without it). The CA's private key is never written: to add
a client or rotate, generate the whole set again.
"""

from __future__ import annotations

import datetime as dt
import ipaddress
from collections.abc import Sequence

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

VALID_DAYS = 365


class Authority:
    """A fresh CA (in memory) that issues certificates.

    Parameters
    ----------
    name : str
        The CA's common name.
    days : int
        Validity of the CA and of what it issues, days.
    """

    def __init__(self, name: str, days: int = VALID_DAYS) -> None:
        self.days = days
        self.key = ec.generate_private_key(ec.SECP256R1())
        subject = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, name)])
        self.cert = (
            self._builder(subject, self.key.public_key())
            .issuer_name(subject)
            .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
            .add_extension(x509.KeyUsage(
                digital_signature=False, content_commitment=False, key_encipherment=False,
                data_encipherment=False, key_agreement=False, key_cert_sign=True, crl_sign=True,
                encipher_only=False, decipher_only=False), critical=True)
            .sign(self.key, hashes.SHA256())
        )

    def _builder(self, subject: x509.Name, public_key) -> x509.CertificateBuilder:
        now = dt.datetime.now(dt.UTC)
        return (x509.CertificateBuilder().subject_name(subject).public_key(public_key)
                .serial_number(x509.random_serial_number())
                .not_valid_before(now - dt.timedelta(minutes=5))  # tolerate clock skew
                .not_valid_after(now + dt.timedelta(days=self.days)))

    def issue(self, common_name: str, server_names: Sequence[str] = (),
              connects: bool = False) -> tuple[bytes, bytes]:
        """A new key and certificate signed by this CA, as PEM ``(key, cert)``.

        With ``server_names`` (host names or IP addresses), a server certificate valid for
        them (and with ``connects`` a client certificate too: a router of a mesh serves its
        clients and connects to other routers); without, a client certificate.
        """
        key = ec.generate_private_key(ec.SECP256R1())
        subject = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, common_name)])
        usage = [ExtendedKeyUsageOID.SERVER_AUTH] if server_names else []
        if connects or not server_names:
            usage.append(ExtendedKeyUsageOID.CLIENT_AUTH)
        builder = (
            self._builder(subject, key.public_key())
            .issuer_name(self.cert.subject)
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .add_extension(x509.ExtendedKeyUsage(usage), critical=False)
        )
        if server_names:
            builder = builder.add_extension(
                x509.SubjectAlternativeName([_general_name(n) for n in server_names]),
                critical=False)
        cert = builder.sign(self.key, hashes.SHA256())
        return _pem_key(key), cert.public_bytes(serialization.Encoding.PEM)

    def cert_pem(self) -> bytes:
        """The CA certificate (PEM), what every party trusts."""
        return self.cert.public_bytes(serialization.Encoding.PEM)


def _general_name(name: str) -> x509.GeneralName:
    try:
        return x509.IPAddress(ipaddress.ip_address(name))
    except ValueError:
        return x509.DNSName(name)


def _pem_key(key: ec.EllipticCurvePrivateKey) -> bytes:
    return key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                             serialization.NoEncryption())
