"""Bearer tokens of ``robomem serve``: the token file, hashing, scopes, the check.

A token is ``rm_<id>_<secret>``: ``<id>`` 12 hex characters (the lookup key) and
``<secret>`` 32 random bytes in urlsafe base64. The token file keeps, per token, its
name, id, scopes, creation time and ``scrypt(secret, salt)`` (n 16384, r 8, p 1), never
the secret. It is JSON, written atomically (a temporary file beside it, then
``os.replace``) with mode 0600::

    {"format": "robomem-tokens", "version": 1, "tokens": [{"name": ..., "id": ...,
     "scopes": ["read"], "created": ..., "salt": hex, "hash": hex,
     "kdf": {"name": "scrypt", "n": 16384, "r": 8, "p": 1}}]}

Scopes are ordered, ``admin`` ⊇ ``write`` ⊇ ``read``. scrypt takes tens of
milliseconds: once a token has been verified, :class:`TokenChecker` remembers
``HMAC-SHA256(process key, token)`` (the key random at start) with what it grants, so
later requests cost one HMAC. The file is read again when its modification time
changes (looked at once a second at most); a removed token stops working then.

This module imports only the standard library: ``robomem serve token ...`` uses it
without the web stack.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import os
import re
import secrets
import threading
import time
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, Literal

from robomem.errors import FormatError, SourceNotFoundError, UsageError

__all__ = [
    "SCOPES",
    "TOKENS_FORMAT",
    "Grant",
    "TokenChecker",
    "TokenEntry",
    "add_token",
    "list_tokens",
    "parse_token",
    "read_tokens",
    "remove_token",
]

TOKENS_FORMAT = "robomem-tokens"
TOKENS_VERSION = 1

SCOPES = ("read", "write", "admin")
"""The scopes, weakest first: each grants what the ones before it grant."""

_KDF = {"name": "scrypt", "n": 16384, "r": 8, "p": 1}
_TOKEN_RE = re.compile(r"^rm_([0-9a-f]{12})_([A-Za-z0-9_-]{43})$")
_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._@-]{0,63}$")


@dataclass(frozen=True)
class TokenEntry:
    """One token as the file keeps it (no secret)."""

    name: str
    id: str
    scopes: tuple[str, ...]
    created: str
    salt: bytes
    hash: bytes
    kdf: dict[str, Any]

    def to_json(self) -> dict[str, Any]:
        """The entry as the token file writes it."""
        return {
            "name": self.name,
            "id": self.id,
            "scopes": list(self.scopes),
            "created": self.created,
            "salt": self.salt.hex(),
            "hash": self.hash.hex(),
            "kdf": dict(self.kdf),
        }


@dataclass(frozen=True)
class Grant:
    """What a verified token grants: its name and its strongest scope."""

    name: str
    level: int  # index into SCOPES

    @property
    def scope(self) -> str:
        """The strongest scope."""
        return SCOPES[self.level]

    def allows(self, scope: str) -> bool:
        """Whether ``scope`` is granted (admin ⊇ write ⊇ read)."""
        return self.level >= SCOPES.index(scope)


def _scrypt(secret: str, salt: bytes, kdf: dict[str, Any]) -> bytes:
    n, r, p = int(kdf["n"]), int(kdf["r"]), int(kdf["p"])
    return hashlib.scrypt(
        secret.encode("ascii"), salt=salt, n=n, r=r, p=p, maxmem=256 * n * r + (1 << 20), dklen=32
    )


def parse_token(token: str) -> tuple[str, str] | None:
    """``(id, secret)`` of a well-formed token, else None."""
    found = _TOKEN_RE.match(token)
    return None if found is None else (found.group(1), found.group(2))


def _bad(path: Path, what: str) -> FormatError:
    return FormatError(
        f"not a robomem token file: {what} (expected JSON {{'format': '{TOKENS_FORMAT}', "
        "'version': 1, 'tokens': [...]}}, as `robomem serve token add` writes)",
        source=str(path),
    )


def read_tokens(path: str | os.PathLike[str], *, missing_ok: bool = False) -> list[TokenEntry]:
    """The tokens of a token file.

    Parameters
    ----------
    path : path-like
        The file.
    missing_ok : bool
        An absent file has no tokens (else SourceNotFoundError).

    Raises
    ------
    SourceNotFoundError
        No such file (unless ``missing_ok``).
    FormatError
        Not a token file, or an entry lacks a field (names it).
    """
    p = Path(path)
    if not p.exists():
        if missing_ok:
            return []
        raise SourceNotFoundError(
            "no such token file (make one with `robomem serve token add`)", source=str(p)
        )
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise _bad(p, str(exc)) from None
    if not isinstance(data, dict) or data.get("format") != TOKENS_FORMAT:
        raise _bad(p, "no 'format' entry 'robomem-tokens'")
    if data.get("version") != TOKENS_VERSION:
        raise _bad(p, f"version {data.get('version')!r}, this robomem reads version 1")
    items = data.get("tokens")
    if not isinstance(items, list):
        raise _bad(p, "'tokens' is not a list")
    out = []
    for k, item in enumerate(items):
        try:
            scopes = tuple(str(s) for s in item["scopes"])
            if not scopes or any(s not in SCOPES for s in scopes):
                raise ValueError(f"scopes {list(scopes)}, expected some of {', '.join(SCOPES)}")
            kdf = dict(item["kdf"])
            if kdf.get("name") != "scrypt":
                raise ValueError(f"kdf {kdf.get('name')!r}, expected scrypt")
            entry = TokenEntry(
                name=str(item["name"]),
                id=str(item["id"]),
                scopes=scopes,
                created=str(item["created"]),
                salt=bytes.fromhex(item["salt"]),
                hash=bytes.fromhex(item["hash"]),
                kdf=kdf,
            )
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise _bad(p, f"tokens[{k}]: {exc!r} missing or invalid") from None
        out.append(entry)
    return out


def _write_tokens(path: Path, entries: list[TokenEntry]) -> None:
    content = {
        "format": TOKENS_FORMAT,
        "version": TOKENS_VERSION,
        "tokens": [e.to_json() for e in entries],
    }
    data = (json.dumps(content, indent=2) + "\n").encode("utf-8")
    path.parent.mkdir(parents=True, exist_ok=True)
    temp = path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp")
    fd = os.open(temp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    try:
        with os.fdopen(fd, "wb") as out:
            out.write(data)
            out.flush()
            os.fsync(out.fileno())
        os.replace(temp, path)  # noqa: PTH105  (the one call that must be atomic)
    finally:
        temp.unlink(missing_ok=True)


def add_token(path: str | os.PathLike[str], name: str, scopes: list[str]) -> str:
    """Make a token, keep its hash in the token file (created when missing), return it.

    Raises
    ------
    UsageError
        A bad name, a name the file has already, or an unknown scope.
    """
    p = Path(path)
    if not _NAME_RE.match(name):
        raise UsageError(
            f"token name {name!r}: expected 1 to 64 letters, digits, '.', '_', '@' or '-'"
        )
    wanted = sorted(set(scopes), key=lambda s: SCOPES.index(s) if s in SCOPES else -1)
    if not wanted or any(s not in SCOPES for s in wanted):
        raise UsageError(f"--scope {scopes}: expected read, write or admin")
    entries = read_tokens(p, missing_ok=True)
    if any(e.name == name for e in entries):
        raise UsageError(f"{p} has a token named {name!r} already (remove it first)")
    ids = {e.id for e in entries}
    token_id = secrets.token_hex(6)
    while token_id in ids:  # pragma: no cover - 48 random bits
        token_id = secrets.token_hex(6)
    secret = secrets.token_urlsafe(32)
    salt = secrets.token_bytes(16)
    entry = TokenEntry(
        name=name,
        id=token_id,
        scopes=tuple(wanted),
        created=datetime.now(UTC).isoformat(timespec="seconds"),
        salt=salt,
        hash=_scrypt(secret, salt, _KDF),
        kdf=dict(_KDF),
    )
    _write_tokens(p, [*entries, entry])
    return f"rm_{token_id}_{secret}"


def list_tokens(path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """Name, id, scopes and creation time of every token (never a secret or hash)."""
    return [
        {"name": e.name, "id": e.id, "scopes": list(e.scopes), "created": e.created}
        for e in read_tokens(path)
    ]


def remove_token(path: str | os.PathLike[str], name: str) -> None:
    """Remove the token ``name`` from the file.

    Raises
    ------
    UsageError
        The file has no such token.
    """
    p = Path(path)
    entries = read_tokens(p)
    kept = [e for e in entries if e.name != name]
    if len(kept) == len(entries):
        names = ", ".join(e.name for e in entries) or "none"
        raise UsageError(f"{p} has no token named {name!r} (it has: {names})")
    _write_tokens(p, kept)


class TokenChecker:
    """Verifies bearer tokens against a token file, for the server.

    Thread-safe. :meth:`verify` returns the :class:`Grant` of a valid token or None.
    """

    _RECHECK_SECONDS = 1.0

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self._key = secrets.token_bytes(32)
        self._lock = threading.Lock()
        self._entries: dict[str, TokenEntry] = {}
        self._cache: dict[str, tuple[bytes, Grant]] = {}  # id -> (HMAC of the token, grant)
        self._mtime: int | None = None
        self._checked = 0.0
        self._load()

    def _load(self) -> None:
        stamp = self.path.stat().st_mtime_ns
        entries = {e.id: e for e in read_tokens(self.path)}
        self._entries, self._cache, self._mtime = entries, {}, stamp

    def _maybe_reload(self) -> None:
        now = time.monotonic()
        if now - self._checked < self._RECHECK_SECONDS:
            return
        with self._lock:
            if now - self._checked < self._RECHECK_SECONDS:
                return
            self._checked = now
            try:
                stamp = self.path.stat().st_mtime_ns
            except OSError:  # removed: no token is valid any more
                self._entries, self._cache, self._mtime = {}, {}, None
                return
            if stamp != self._mtime:
                try:
                    self._load()
                except (FormatError, SourceNotFoundError):
                    # A broken file (half edited by hand): keep none rather than old ones.
                    self._entries, self._cache, self._mtime = {}, {}, stamp

    def cached(self, token: str) -> Grant | Literal[False] | None:
        """The grant of a token seen before (fast), None if it is not valid for sure,
        or False when only :meth:`verify` (scrypt) can tell."""
        self._maybe_reload()
        parsed = parse_token(token)
        if parsed is None or parsed[0] not in self._entries:
            return None
        known = self._cache.get(parsed[0])
        if known is None:
            return False
        mac = hmac.new(self._key, token.encode("ascii"), hashlib.sha256).digest()
        return known[1] if hmac.compare_digest(mac, known[0]) else False

    def verify(self, token: str) -> Grant | None:
        """The grant of ``token``, or None when it is malformed, unknown or wrong."""
        found = self.cached(token)
        if found is not False:
            return found
        parsed = parse_token(token)
        assert parsed is not None
        entry = self._entries.get(parsed[0])
        if entry is None:
            return None
        digest = _scrypt(parsed[1], entry.salt, entry.kdf)
        if not hmac.compare_digest(digest, entry.hash):
            return None
        grant = Grant(entry.name, max(SCOPES.index(s) for s in entry.scopes))
        mac = hmac.new(self._key, token.encode("ascii"), hashlib.sha256).digest()
        with self._lock:
            if self._entries.get(entry.id) is entry:  # not reloaded meanwhile
                self._cache[entry.id] = (mac, grant)
        return grant
