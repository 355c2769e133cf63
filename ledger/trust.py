"""Authorship: the one module that signs and issues certificates (`cryptography`; no hand-rolled crypto).

**Seals.** The hash chain proves integrity, not authorship: anyone can extend it. The governor therefore
signs, with its Ed25519 key, the last (seq, hash) of every batch it appends: a `Seal`. The chain makes one
seal authenticate every event before it, so a reader holding the governor's public key accepts an envelope
only once a valid seal covers it — a seal on a later seq whose hash the chain reaches. Seals travel with each
publication and range reply and are stored in the ledger file beside the events (never inside the hashed
events: a ledger's head hash is the same whether or not it was signed, so a signed processes run and an
unsigned in-process run can be compared hash for hash). The signed message is ``SEAL_CONTEXT ||
"<seq>:<hash>"``; the context string keeps a seal from being mistaken for any other Ed25519 signature made
with the same key.

**Certificates.** A site CA (ECDSA P-256, self-signed) issues one certificate per participant whose common
name is the participant id — the name Zenoh's access control keys its rules on. A certificate names its role:
a listener's (the router's, and the governor's, which may listen) carries subjectAltNames for the hosts it is
reached at and both TLS server and client usages; every other participant's is client-only, with no host name
at all. A client checks the server's name on connect (rustls), so only a listener's certificate can answer as
the router or the governor: a robot's key put in the router's place is refused. Private keys are written PKCS#8
PEM with mode 0600; nothing here overwrites a file.
"""

from __future__ import annotations

import datetime
import ipaddress
import os
from pathlib import Path

import msgspec
from cryptography import x509
from cryptography.exceptions import InvalidSignature
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey, Ed25519PublicKey
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from .errors import LedgerError

SEAL_CONTEXT = b"forestboard ledger seal v1\n"
CERT_DAYS = 3650


class TrustError(LedgerError):
    """A key or certificate file is missing, unreadable or of the wrong kind (one line, naming the file)."""


class Seal(msgspec.Struct, frozen=True, kw_only=True):
    """The governor's signature over the ledger up to and including `seq` (whose envelope hash is `hash`)."""

    seq: int
    hash: str
    sig: str  # 64-byte Ed25519 signature, hex


def seal_message(seq: int, hash_hex: str) -> bytes:
    """The bytes a seal on (`seq`, `hash_hex`) signs: the context string, then "<seq>:<hash>"."""
    return SEAL_CONTEXT + b"%d:%s" % (seq, hash_hex.encode("ascii"))


class Signer:
    """Seals (seq, hash) pairs with the governor's private key."""

    def __init__(self, key: Ed25519PrivateKey) -> None:
        self._key = key
        self.public_key = public_key_hex(key.public_key())

    @classmethod
    def generate(cls) -> Signer:
        """A signer with a new random Ed25519 key."""
        return cls(Ed25519PrivateKey.generate())

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Signer:
        """The signer whose private key is the PEM file at `path`; TrustError if it is not an Ed25519 key."""
        key = _load_private(Path(path))
        if not isinstance(key, Ed25519PrivateKey):
            raise TrustError(f"{path}: not an Ed25519 private key")
        return cls(key)

    def sign(self, seq: int, hash_hex: str) -> Seal:
        """The seal over the ledger up to `seq`, whose envelope hash is `hash_hex`."""
        return Seal(seq=seq, hash=hash_hex, sig=self._key.sign(seal_message(seq, hash_hex)).hex())

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the private key to a new file at `path` (PKCS#8 PEM, mode 0600)."""
        _write_private(Path(path), self._key.private_bytes(
            serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8, serialization.NoEncryption()))

    def verifier(self) -> SealVerifier:
        """A verifier trusting this signer's public key."""
        return SealVerifier.from_hex(self.public_key)


class SealVerifier:
    """Checks seals against one trusted public key. `check` never raises on bad input: it says why not."""

    def __init__(self, key: Ed25519PublicKey) -> None:
        self._key = key
        self.public_key = public_key_hex(key)

    @classmethod
    def from_hex(cls, raw_hex: str) -> SealVerifier:
        """A verifier trusting the raw Ed25519 public key `raw_hex`; TrustError if it is not one."""
        try:
            return cls(Ed25519PublicKey.from_public_bytes(bytes.fromhex(raw_hex)))
        except ValueError as err:
            raise TrustError(f"not an Ed25519 public key: {err}") from None

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> SealVerifier:
        """A verifier trusting the PEM public key file at `path`; TrustError if it is not an Ed25519 key."""
        p = Path(path)
        try:
            data = p.read_bytes()
        except OSError as err:
            raise TrustError(f"{p}: cannot read the public key ({err.strerror})") from None
        try:
            key = serialization.load_pem_public_key(data)
        except ValueError:
            raise TrustError(f"{p}: not a PEM public key") from None
        if not isinstance(key, Ed25519PublicKey):
            raise TrustError(f"{p}: not an Ed25519 public key")
        return cls(key)

    def check(self, seal: Seal) -> str | None:
        """None if `seal` is a valid signature by the trusted key, else the reason it is not."""
        try:
            sig = bytes.fromhex(seal.sig)
            self._key.verify(sig, seal_message(seal.seq, seal.hash))
        except (ValueError, InvalidSignature):
            return f"seal on seq {seal.seq} is not signed by the trusted key {self.public_key[:16]}…"
        return None

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the trusted public key to a new file at `path` (PEM, mode 0644)."""
        data = self._key.public_bytes(serialization.Encoding.PEM,
                                      serialization.PublicFormat.SubjectPublicKeyInfo)
        _write_new(Path(path), data, 0o644)


def public_key_hex(key: Ed25519PublicKey) -> str:
    """The raw bytes of `key`, hex: how a seal names the key that made it."""
    return key.public_bytes(serialization.Encoding.Raw, serialization.PublicFormat.Raw).hex()


# -- certificates --------------------------------------------------------------------------------------------


class CertificateAuthority:
    """A site CA: issues participant certificates whose common name is the participant id."""

    def __init__(self, key: ec.EllipticCurvePrivateKey, cert: x509.Certificate) -> None:
        self.key, self.cert = key, cert

    @classmethod
    def generate(cls, name: str = "forestboard site CA") -> CertificateAuthority:
        """A new self-signed site CA (ECDSA P-256) named `name`."""
        key = ec.generate_private_key(ec.SECP256R1())
        subject = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, name)])
        now = _now()
        cert = (x509.CertificateBuilder().subject_name(subject).issuer_name(subject)
                .public_key(key.public_key())
                .serial_number(x509.random_serial_number()).not_valid_before(now)
                .not_valid_after(now + datetime.timedelta(days=CERT_DAYS))
                .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
                .add_extension(x509.KeyUsage(digital_signature=True, key_cert_sign=True, crl_sign=True,
                                             content_commitment=False, key_encipherment=False,
                                             data_encipherment=False, key_agreement=False,
                                             encipher_only=False, decipher_only=False), critical=True)
                .sign(key, hashes.SHA256()))
        return cls(key, cert)

    def issue(self, common_name: str, hosts: tuple[str, ...] = ()) -> tuple[bytes, bytes]:
        """(certificate PEM, private key PEM) for participant `common_name`: a listener's, valid for `hosts`
        (names/IPs), when any are given, else a client-only one naming no host."""
        key = ec.generate_private_key(ec.SECP256R1())
        now = _now()
        builder = (x509.CertificateBuilder()
                   .subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, common_name)]))
                   .issuer_name(self.cert.subject).public_key(key.public_key())
                   .serial_number(x509.random_serial_number()).not_valid_before(now)
                   .not_valid_after(now + datetime.timedelta(days=CERT_DAYS))
                   .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True))
        usages = [ExtendedKeyUsageOID.CLIENT_AUTH]
        if hosts:
            builder = builder.add_extension(x509.SubjectAlternativeName(_host_names(hosts)), critical=False)
            usages.insert(0, ExtendedKeyUsageOID.SERVER_AUTH)
        cert = (builder.add_extension(x509.ExtendedKeyUsage(usages), critical=False)
                .sign(self.key, hashes.SHA256()))
        return cert.public_bytes(serialization.Encoding.PEM), _key_pem(key)

    def save(self, cert_path: Path, key_path: Path) -> None:
        """Write the CA's certificate (0644) and private key (0600) to new files."""
        _write_new(cert_path, self.cert.public_bytes(serialization.Encoding.PEM), 0o644)
        _write_private(key_path, _key_pem(self.key))


def common_name(cert_pem: bytes) -> str:
    """The common name of a PEM certificate (the participant id)."""
    cert = x509.load_pem_x509_certificate(cert_pem)
    return str(cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value)


def _host_names(hosts: tuple[str, ...]) -> list[x509.GeneralName]:
    """`hosts` as subjectAltNames: an IP address entry for each address, a DNS name for the others."""
    alt: list[x509.GeneralName] = []
    for h in hosts:
        try:
            alt.append(x509.IPAddress(ipaddress.ip_address(h)))
        except ValueError:
            alt.append(x509.DNSName(h))
    return alt


# -- files ---------------------------------------------------------------------------------------------------


def _now() -> datetime.datetime:
    return datetime.datetime.now(datetime.UTC) - datetime.timedelta(minutes=5)  # tolerate clock skew


def _key_pem(key: ec.EllipticCurvePrivateKey) -> bytes:
    return key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                             serialization.NoEncryption())


def _load_private(path: Path) -> object:
    try:
        data = path.read_bytes()
    except OSError as err:
        raise TrustError(f"{path}: cannot read the private key ({err.strerror})") from None
    try:
        return serialization.load_pem_private_key(data, password=None)
    except (ValueError, TypeError):
        raise TrustError(f"{path}: not an unencrypted PEM private key") from None


def _write_private(path: Path, data: bytes) -> None:
    _write_new(path, data, 0o600)


def _write_new(path: Path, data: bytes, mode: int) -> None:
    """Create `path` with `mode` from the start (a private key is never readable by others, not even briefly);
    an existing file is an error, never overwritten."""
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, mode)
    except FileExistsError:
        raise TrustError(f"{path}: exists; not overwritten") from None
    except OSError as err:
        raise TrustError(f"{path}: cannot write ({err.strerror})") from None
    with os.fdopen(fd, "wb") as f:
        f.write(data)


# -- the key directory ---------------------------------------------------------------------------------------


class KeyDir:
    """A folder of keys, in the layout `forestboard keys DIR` writes: at the top of DIR, the issuer's files; in
    each participant's bundle `DIR/<id>/` (itself a KeyDir, what `--keys` names), only what `<id>` needs.

    | file                 | what                                                   | where         | mode  |
    | ca.pem               | the site CA's certificate, the only root a link trusts | DIR, bundles  | 0644  |
    | ca.key               | the site CA's private key (keep it offline)            | DIR only      | 0600  |
    | <id>.pem             | participant <id>'s certificate (CN = <id>)             | DIR/<id>/     | 0644  |
    | <id>.key             | its private key                                        | DIR/<id>/     | 0600  |
    | <id>.json5           | its Zenoh config (files named relative to the bundle)  | DIR/<id>/     | 0600  |
    | governor-signing.key | the governor's Ed25519 ledger-signing key              | DIR/governor/ | 0600  |
    | governor-signing.pub | its public key: what `replay --keys` and peers trust   | DIR, bundles  | 0644  |
    | manifest.json        | scenario, seed, mission prefix, participants, roles    | DIR, bundles  | 0644  |

    Every folder is 0700.
    """

    SIGNING_KEY = "governor-signing.key"
    SIGNING_PUB = "governor-signing.pub"
    MANIFEST = "manifest.json"

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)

    def file(self, name: str) -> Path:
        """The path of file `name` in the directory."""
        return self.path / name

    def bundle(self, pid: str) -> KeyDir:
        """Participant `pid`'s bundle, `DIR/<pid>/`."""
        return KeyDir(self.path / pid)

    def cert(self, pid: str) -> Path:
        """The path of participant `pid`'s certificate."""
        return self.path / f"{pid}.pem"

    def key(self, pid: str) -> Path:
        """The path of participant `pid`'s private key."""
        return self.path / f"{pid}.key"

    def config(self, pid: str) -> Path:
        """The path of participant `pid`'s Zenoh config."""
        return self.path / f"{pid}.json5"

    def signer(self) -> Signer:
        """The governor's signer, from its signing key."""
        return Signer.load(self.file(self.SIGNING_KEY))

    def verifier(self) -> SealVerifier:
        """A verifier trusting the governor's public signing key."""
        return SealVerifier.load(self.file(self.SIGNING_PUB))

    def require(self, pid: str) -> Path:
        """The config of participant `pid`, or a TrustError saying the directory holds none for it."""
        if not self.path.is_dir():
            raise TrustError(f"{self.path}: no such key directory (make one with `forestboard keys`)")
        conf = self.config(pid)
        if not conf.is_file():
            hint = f"; its bundle is {self.path / pid}" if self.bundle(pid).config(pid).is_file() else ""
            raise TrustError(f"{self.path}: holds no identity for {pid!r} ({conf.name} is missing{hint})")
        return conf
