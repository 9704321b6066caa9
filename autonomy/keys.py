"""Per-robot Ed25519 keys: proof of who created a task.

The frame layer (:mod:`autonomy.codec`) authenticates each frame with an HMAC of its
*sender*. Sync must relay other writers' tasks (anti-entropy, a dead robot's work), so a
sender's MAC says nothing about a task's *creator*, and with symmetric keys every holder of
the team's keys could forge a task in another writer's name. Here each writer (every robot
and mission control) holds an Ed25519 private key; it signs a task's immutable fields once,
when it creates the task (:func:`task_bytes`), and the 64-byte signature travels with the
task in every DELTA that carries it, relays included. A replica accepts a task new to it only
if the signature verifies under the creator's public key (:meth:`CreatorKeys.verify_task`).

Keys come from a key directory (``<id>.key``: the private key, PKCS#8 PEM or the raw 32-byte
seed; ``<id>.pub``: the public key, SubjectPublicKeyInfo PEM or raw 32 bytes) written by
``fieldsim keygen`` (:func:`write_key_dir`) and named in the scenario's
``security.keys_dir``. :func:`derive_keys` derives them from the scenario seed instead
(``stream(seed, "keys", id)``): a convenience for tests and simulation runs, *not security*
— anyone who knows the seed knows every private key.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from cryptography.exceptions import InvalidSignature
from cryptography.hazmat.primitives import serialization
from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey, Ed25519PublicKey

from autonomy.seeding import stream

#: Length of an Ed25519 signature.
SIG_LEN = 64
#: Domain separation: these bytes are only ever a task creation, never another message.
_DOMAIN = b"fieldsim/task-creation/v1\x00"


class KeyFileError(ValueError):
    """A key file is missing, unreadable or not an Ed25519 key (the message names it)."""


def task_bytes(t: Any) -> bytes:
    """Canonical bytes of a task's immutable fields: what its creator signs.

    ``[id, kind, x, y, creator, params, duration]`` as compact JSON with sorted keys and
    ASCII escapes, behind a domain prefix. Deterministic: floats print as Python's shortest
    round-trip ``repr`` (so the decoded ``float`` of a received task gives the same bytes as
    the creator's), tuples and lists print alike, and hostile strings (lone surrogates) are
    escaped rather than raised on.
    """
    body = json.dumps([t.id, t.kind, float(t.x), float(t.y), t.creator, t.params,
                       float(t.duration)], sort_keys=True, separators=(",", ":"),
                      ensure_ascii=True)
    return _DOMAIN + body.encode("ascii")


def _public_raw(pub: Ed25519PublicKey) -> bytes:
    return pub.public_bytes(serialization.Encoding.Raw, serialization.PublicFormat.Raw)


class CreatorKeys:
    """Public keys of the team's writers and the private keys held here.

    A real robot holds every writer's public key and its own private key only
    (:meth:`for_node`); a simulation that runs the whole team in one process holds all of
    them and hands each node its own view.

    Args:
        public: Writer id → its public key.
        private: Writer id → its private key (the public key is derived from it when
            ``public`` lacks it).
    """

    def __init__(self, public: Mapping[str, Ed25519PublicKey],
                 private: Mapping[str, Ed25519PrivateKey] | None = None) -> None:
        self._private = dict(private or {})
        self._public = dict(public)
        for node, sk in self._private.items():
            pk = sk.public_key()
            have = self._public.setdefault(node, pk)
            if _public_raw(have) != _public_raw(pk):
                raise KeyFileError(f"{node}: private key does not match its public key")

    @property
    def writers(self) -> list[str]:
        """Ids with a public key, sorted."""
        return sorted(self._public)

    def can_sign(self, node_id: str) -> bool:
        """True if the private key of ``node_id`` is held here."""
        return node_id in self._private

    def for_node(self, node_id: str) -> CreatorKeys:
        """What node ``node_id`` holds: every public key, and only its own private key."""
        own = {node_id: self._private[node_id]} if node_id in self._private else {}
        return CreatorKeys(self._public, own)

    def public_raw(self, node_id: str) -> bytes | None:
        """The raw 32-byte public key of a writer, or None."""
        pk = self._public.get(node_id)
        return None if pk is None else _public_raw(pk)

    def sign_task(self, t: Any) -> bytes:
        """Sign a task's immutable fields with its creator's private key.

        Raises:
            KeyError: The creator's private key is not held here.
        """
        return self._private[t.creator].sign(task_bytes(t))

    def verify_task(self, t: Any, sig: bytes | None) -> bool:
        """True if ``sig`` is the creator's signature of the task's immutable fields."""
        pk = self._public.get(t.creator)
        if pk is None or not isinstance(sig, bytes) or len(sig) != SIG_LEN:
            return False
        try:
            pk.verify(sig, task_bytes(t))
        except InvalidSignature:
            return False
        return True


# ---------------------------------------------------------------------- derivation
def derived_private_key(seed: int, node_id: str) -> Ed25519PrivateKey:
    """The private key of ``node_id`` derived from a scenario seed (not secret)."""
    return Ed25519PrivateKey.from_private_bytes(stream(seed, "keys", node_id).bytes(32))


def derive_keys(seed: int, ids: Iterable[str]) -> CreatorKeys:
    """Every writer's key pair from the scenario seed: ``stream(seed, "keys", id)``.

    A test and simulation convenience, **not security**: whoever knows the seed can sign
    as anyone. Real deployments load a key directory (:func:`load_key_dir`).
    """
    return CreatorKeys({}, {i: derived_private_key(seed, i) for i in ids})


# ---------------------------------------------------------------------- files
def _check_id(node_id: str) -> None:
    if (not node_id or node_id in (".", "..") or any(c in node_id for c in "/\\:\0")
            or len(node_id.encode()) > 255):
        raise KeyFileError(f"bad node id {node_id!r} (1..255 bytes, no '/', '\\', ':')")


def _read(path: Path) -> bytes:
    try:
        return path.read_bytes()
    except FileNotFoundError:
        raise KeyFileError(f"{path}: key file not found") from None
    except OSError as e:
        raise KeyFileError(f"{path}: cannot read key file ({e.strerror})") from None


def load_private_key(path: str | os.PathLike) -> Ed25519PrivateKey:
    """An Ed25519 private key from a PKCS#8 PEM file or a raw 32-byte seed file.

    Raises:
        KeyFileError: Missing, unreadable or not an Ed25519 private key (names the file).
    """
    p = Path(path)
    data = _read(p)
    try:
        if len(data) == 32 and not data.startswith(b"-----"):
            return Ed25519PrivateKey.from_private_bytes(data)
        key = serialization.load_pem_private_key(data, password=None)
    except (ValueError, TypeError):
        raise KeyFileError(f"{p}: corrupt: not an Ed25519 private key "
                           "(expected PEM PKCS#8 or raw 32 B)") from None
    if not isinstance(key, Ed25519PrivateKey):
        raise KeyFileError(f"{p}: not an Ed25519 private key ({type(key).__name__})")
    return key


def load_public_key(path: str | os.PathLike) -> Ed25519PublicKey:
    """An Ed25519 public key from a SubjectPublicKeyInfo PEM file or raw 32 bytes.

    Raises:
        KeyFileError: Missing, unreadable or not an Ed25519 public key (names the file).
    """
    p = Path(path)
    data = _read(p)
    try:
        if len(data) == 32 and not data.startswith(b"-----"):
            return Ed25519PublicKey.from_public_bytes(data)
        key = serialization.load_pem_public_key(data)
    except (ValueError, TypeError):
        raise KeyFileError(f"{p}: corrupt: not an Ed25519 public key "
                           "(expected PEM or raw 32 B)") from None
    if not isinstance(key, Ed25519PublicKey):
        raise KeyFileError(f"{p}: not an Ed25519 public key ({type(key).__name__})")
    return key


def load_key_dir(path: str | os.PathLike, ids: Iterable[str],
                 private: Iterable[str] | None = None) -> CreatorKeys:
    """The team's keys from a key directory.

    Args:
        path: The directory (``<id>.pub`` for every writer, ``<id>.key`` for those whose
            private key this process needs).
        ids: Every writer of the team (each needs a public key).
        private: Writers whose private key must be loaded (default: all of ``ids``, as a
            simulation of the whole team needs; a single robot's process names itself).

    Raises:
        KeyFileError: The directory or a key file is missing or corrupt, or a private key
            does not match its public key (the message names the file).
    """
    d = Path(path)
    if not d.is_dir():
        raise KeyFileError(f"{d}: key directory not found")
    ids = list(ids)
    want = ids if private is None else list(private)
    for i in ids + want:
        _check_id(i)
    pub = {i: load_public_key(d / f"{i}.pub") for i in ids}
    priv = {i: load_private_key(d / f"{i}.key") for i in want}
    for i, sk in priv.items():
        if i in pub and _public_raw(sk.public_key()) != _public_raw(pub[i]):
            raise KeyFileError(f"{d / f'{i}.key'}: does not match {d / f'{i}.pub'}")
    return CreatorKeys(pub, priv)


def write_key_dir(path: str | os.PathLike, ids: Iterable[str], seed: int | None = None,
                  force: bool = False) -> list[Path]:
    """Write ``<id>.key`` (PKCS#8 PEM, mode 0600) and ``<id>.pub`` (PEM) for every id.

    Args:
        path: The directory (created if missing).
        ids: Writer ids.
        seed: Derive the keys from this scenario seed (:func:`derived_private_key`: the same
            keys a run with ``security.sign_creations`` and no key directory uses; not
            secret); None: fresh keys from ``os.urandom``.
        force: Overwrite existing files.

    Returns:
        The files written.

    Raises:
        KeyFileError: A bad id, an existing file without ``force``, or an unwritable path.
    """
    d = Path(path)
    ids = list(ids)
    if not ids:
        raise KeyFileError("no node ids given")
    for i in ids:
        _check_id(i)
    if len(set(ids)) != len(ids):
        raise KeyFileError(f"duplicate node ids in {ids}")
    files = [(d / f"{i}.key", d / f"{i}.pub") for i in ids]
    if not force:
        for f in (f for pair in files for f in pair):
            if f.exists():
                raise KeyFileError(f"{f}: exists (use --force to overwrite)")
    out: list[Path] = []
    try:
        d.mkdir(parents=True, exist_ok=True)
        for i, (kf, pf) in zip(ids, files, strict=True):
            sk = (derived_private_key(seed, i) if seed is not None
                  else Ed25519PrivateKey.from_private_bytes(os.urandom(32)))
            pem = sk.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                                   serialization.NoEncryption())
            fd = os.open(kf, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
            with os.fdopen(fd, "wb") as fh:
                fh.write(pem)
            os.chmod(kf, 0o600)
            pf.write_bytes(sk.public_key().public_bytes(
                serialization.Encoding.PEM, serialization.PublicFormat.SubjectPublicKeyInfo))
            out += [kf, pf]
    except OSError as e:
        raise KeyFileError(f"{e.filename or d}: cannot write key file ({e.strerror})") from None
    return out
