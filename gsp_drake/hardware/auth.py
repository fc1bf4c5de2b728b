"""The link's shared key and its message tags.

A key file holds 32 random bytes as 64 hexadecimal characters (one line; ``gsp-drake lcm-key
FILE`` writes one with mode 0600). Every ``lcmt_gsp_status`` and ``lcmt_gsp_command`` ends in
``byte auth[32]``: HMAC-SHA256(key, the message's LCM encoding with ``auth`` set to 32 zero
bytes). As ``auth`` is the last field, that is the encoding's bytes before the tag followed by
32 zero bytes, so a platform's own driver computes it without an LCM library. Without a key
(``memq://``, or ``udpm://`` with ``--insecure``) the tag is 32 zero bytes and not checked.
"""

import hashlib
import hmac
import os
import secrets
import stat
from pathlib import Path

KEY_BYTES = 32
TAG_BYTES = 32
ZERO_TAG = bytes(TAG_BYTES)


class KeyFileError(ValueError):
    """A key file that cannot be used (missing, readable by others, malformed): one line."""


def write_key(path: str | os.PathLike) -> Path:
    """Writes a new random key to ``path`` (mode 0600, created; an existing file is refused,
    as overwriting a key locks out every program that holds the old one)."""
    path = Path(path)
    if path.exists():
        raise KeyFileError(f"{path}: exists; a key is written once (remove it first to make a "
                           "new one, and give the new one to both programs)")
    if not path.parent.is_dir():
        raise KeyFileError(f"{path}: its folder {path.parent} does not exist")
    text = secrets.token_bytes(KEY_BYTES).hex() + "\n"
    descriptor = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(descriptor, "w") as file:
        file.write(text)
    os.chmod(path, 0o600)  # whatever the umask
    return path


def read_key(path: str | os.PathLike) -> bytes:
    """The 32-byte key in ``path``; ``KeyFileError`` naming what is wrong: missing, not a
    regular file, readable or writable by group or others (``chmod 600 FILE``), or not 64
    hexadecimal characters."""
    path = Path(path)
    try:
        info = path.stat()
    except OSError as error:
        raise KeyFileError(f"`key_file` {path}: {error.strerror or error}") from None
    if not stat.S_ISREG(info.st_mode):
        raise KeyFileError(f"`key_file` {path}: not a regular file")
    if info.st_mode & 0o077:
        raise KeyFileError(f"`key_file` {path}: mode {stat.S_IMODE(info.st_mode):04o} lets "
                           f"group or others read it: chmod 600 {path}")
    try:
        text = path.read_text(encoding="ascii").strip()
    except (OSError, UnicodeDecodeError) as error:
        raise KeyFileError(f"`key_file` {path}: cannot be read as text ({error})") from None
    if len(text) != 2 * KEY_BYTES or any(c not in "0123456789abcdefABCDEF" for c in text):
        raise KeyFileError(f"`key_file` {path}: must hold {2 * KEY_BYTES} hexadecimal characters "
                           f"(`write_key` writes one), got {len(text)} characters")
    return bytes.fromhex(text)


def tag(key: bytes, unsigned: bytes) -> bytes:
    """HMAC-SHA256(key, ``unsigned``): ``unsigned`` is the encoding with a zero tag."""
    return hmac.new(key, unsigned, hashlib.sha256).digest()


def sign(key: bytes | None, unsigned: bytes) -> bytes:
    """The message ``unsigned`` (its last 32 bytes the zero tag) with its tag filled in; as
    it is without a key."""
    if key is None:
        return unsigned
    return unsigned[:-TAG_BYTES] + hmac.new(key, unsigned, hashlib.sha256).digest()


def verify(key: bytes | None, data: bytes) -> bool:
    """Whether ``data`` (a whole message) carries the tag ``key`` gives it; True without a
    key. Compared in constant time."""
    if key is None:
        return True
    body = data[:-TAG_BYTES]
    expected = hmac.new(key, body + ZERO_TAG, hashlib.sha256).digest()
    return hmac.compare_digest(expected, data[-TAG_BYTES:])
