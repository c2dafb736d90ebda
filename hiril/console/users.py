"""Operators' credentials of the console: one user per operator, passwords hashed with scrypt.

    python -m hiril.console.users add alice --file users.toml     # prompts twice, or reads one line of stdin
    python -m hiril.console.users remove alice --file users.toml
    python -m hiril.console.users list --file users.toml

The users file (``--users`` of ``python -m hiril.console``) is TOML, read with tomllib::

    [users."alice"]
    password_hash = "scrypt$16384$8$1$<salt>$<key>"

``scrypt$N$r$p$salt$key``: hashlib.scrypt (RFC 7914) with cost N, block size r and parallelism p,
a random 16-byte salt per user, a 32-byte key; salt and key in unpadded URL-safe base64. Only the
hash is stored; the tool writes the file with mode 0600.
"""

from __future__ import annotations

import base64
import getpass
import hashlib
import hmac
import logging
import os
import secrets
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

import tomllib
import tyro

from hiril.console.config import check_operator_name

log = logging.getLogger(__name__)

SCRYPT_N, SCRYPT_R, SCRYPT_P = 2**14, 8, 1  # 16 MiB and ~50 ms per hash: OWASP's minimum for scrypt
SALT_BYTES, KEY_BYTES = 16, 32
MIN_PASSWORD_CHARS = 8
MAX_PASSWORD_CHARS = 1024
_MAX_MEM = 128 * 1024 * 1024  # refuse stored parameters that would need more (a tampered file as a DoS)


def _b64(b: bytes) -> str:
    return base64.urlsafe_b64encode(b).decode().rstrip("=")


def _unb64(s: str) -> bytes:
    return base64.urlsafe_b64decode(s + "=" * (-len(s) % 4))


def check_password(password: str) -> str:
    """``password`` if it has MIN_PASSWORD_CHARS to MAX_PASSWORD_CHARS characters, else ValueError."""
    if not isinstance(password, str) or not MIN_PASSWORD_CHARS <= len(password) <= MAX_PASSWORD_CHARS:
        raise ValueError(f"a password needs {MIN_PASSWORD_CHARS} to {MAX_PASSWORD_CHARS} characters")
    return password


def hash_password(password: str, salt: bytes | None = None) -> str:
    """The ``scrypt$N$r$p$salt$key`` string of ``password`` (a fresh random salt unless given)."""
    salt = secrets.token_bytes(SALT_BYTES) if salt is None else salt
    key = hashlib.scrypt(password.encode(), salt=salt, n=SCRYPT_N, r=SCRYPT_R, p=SCRYPT_P, dklen=KEY_BYTES,
                         maxmem=_MAX_MEM)
    return f"scrypt${SCRYPT_N}${SCRYPT_R}${SCRYPT_P}${_b64(salt)}${_b64(key)}"


def parse_hash(stored: str) -> tuple[int, int, int, bytes, bytes]:
    """(N, r, p, salt, key) of a stored hash; ValueError that says what is wrong with it."""
    parts = stored.split("$") if isinstance(stored, str) else []
    if len(parts) != 6 or parts[0] != "scrypt":
        raise ValueError("password_hash must look like scrypt$N$r$p$salt$key (make it with python -m "
                         "hiril.console.users add NAME --file PATH)")
    try:
        n, r, p = int(parts[1]), int(parts[2]), int(parts[3])
        salt, key = _unb64(parts[4]), _unb64(parts[5])
    except ValueError as exc:
        raise ValueError(f"password_hash has a bad number or base64 field: {exc}") from None
    if n < 2 or n & (n - 1) or not 1 <= r <= 64 or not 1 <= p <= 16 or 128 * n * r * p > _MAX_MEM:
        raise ValueError(f"password_hash has unusable scrypt parameters N={n} r={r} p={p} (N a power of 2; "
                         f"at most {_MAX_MEM >> 20} MiB)")
    if len(salt) < 8 or len(key) < 16:
        raise ValueError("password_hash has a salt under 8 or a key under 16 bytes")
    return n, r, p, salt, key


def verify_password(password: str, stored: str) -> bool:
    """Whether ``password`` matches ``stored`` (constant-time compare); ValueError for a malformed hash."""
    n, r, p, salt, key = parse_hash(stored)
    if not isinstance(password, str) or len(password) > MAX_PASSWORD_CHARS:
        return False
    got = hashlib.scrypt(password.encode(), salt=salt, n=n, r=r, p=p, dklen=len(key), maxmem=_MAX_MEM + (1 << 20))
    return hmac.compare_digest(got, key)


def load_users(path: str | Path) -> dict[str, str]:
    """Operator name -> stored hash from a users file; ValueError naming the file and what to fix."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ValueError(f"users file {path} does not exist: make it with python -m hiril.console.users add "
                         f"NAME --file {path}") from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ValueError(f"users file {path}: cannot read it as TOML ({exc})") from None
    users = data.get("users", {})
    if not isinstance(users, dict) or set(data) - {"users"}:
        raise ValueError(f"users file {path}: expected only [users.NAME] tables with a password_hash")
    out = {}
    for name, entry in users.items():
        try:
            check_operator_name(name)
            if not isinstance(entry, dict) or set(entry) != {"password_hash"}:
                raise ValueError("needs exactly one key, password_hash")
            parse_hash(entry["password_hash"])
        except ValueError as exc:
            raise ValueError(f"users file {path}, user {name!r}: {exc}") from None
        out[name] = entry["password_hash"]
    return out


def save_users(path: str | Path, users: dict[str, str]) -> None:
    """Write ``users`` (name -> hash) to ``path`` atomically, readable by its owner only (0600)."""
    path = Path(path)
    lines = ["# Operators of python -m hiril.console --users (written by python -m hiril.console.users).", ""]
    for name in sorted(users):
        parse_hash(users[name])
        lines += [f'[users."{check_operator_name(name)}"]', f'password_hash = "{users[name]}"', ""]
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write("\n".join(lines))
    os.replace(tmp, path)


class UsersFile:
    """The users file as the console reads it: re-read when it changes (adding a user needs no restart);
    a file that turns bad keeps the last good users and says so in the log."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._stamp: tuple[int, int] | None = None
        self._users: dict[str, str] = {}
        self._reload()

    def _reload(self) -> None:
        try:
            st = self.path.stat()
            stamp = (st.st_mtime_ns, st.st_size)
        except OSError as exc:
            if self._stamp is None:
                raise ValueError(f"users file {self.path}: {exc}") from None
            log.warning("users file %s: %s (keeping the %d users read before)", self.path, exc, len(self._users))
            return
        if stamp == self._stamp:
            return
        try:
            self._users = load_users(self.path)
        except ValueError as exc:
            if self._stamp is None:
                raise
            log.warning("%s (keeping the %d users read before)", exc, len(self._users))
        self._stamp = stamp

    def get(self, name: str) -> str | None:
        """The stored hash of operator ``name`` (None if there is no such user)."""
        self._reload()
        return self._users.get(name)

    def __len__(self) -> int:
        return len(self._users)


# -- CLI ------------------------------------------------------------------------------
def read_password(stream=None) -> str:
    """The new password: prompted twice on a terminal, else the first line of ``stream`` (stdin)."""
    stream = sys.stdin if stream is None else stream
    if stream.isatty():
        pw = getpass.getpass("password: ")
        if getpass.getpass("again: ") != pw:
            raise ValueError("the two passwords differ")
    else:
        pw = stream.readline().rstrip("\r\n")
    return check_password(pw)


@dataclass(frozen=True)
class Add:
    """Add an operator; the password is prompted for (twice), or read as one line of stdin."""

    name: tyro.conf.Positional[str]
    """Operator name (1-32 of A-Z a-z 0-9 _ . -): what the roster shows."""
    file: Path = Path("users.toml")
    """The users file (created if absent)."""
    replace: bool = False
    """Set a new password for an operator that exists (otherwise refused)."""


@dataclass(frozen=True)
class Remove:
    """Remove an operator (a logged-in page of theirs keeps its session until it logs out)."""

    name: tyro.conf.Positional[str]
    file: Path = Path("users.toml")


@dataclass(frozen=True)
class ListUsers:
    """List the operators of a users file."""

    file: Path = Path("users.toml")


Command = (Annotated[Add, tyro.conf.subcommand("add")] | Annotated[Remove, tyro.conf.subcommand("remove")]
           | Annotated[ListUsers, tyro.conf.subcommand("list")])


def run(cmd: Add | Remove | ListUsers) -> str:
    """Carry out one command; what to print. ValueError for anything to fix."""
    users = load_users(cmd.file) if cmd.file.exists() or not isinstance(cmd, Add) else {}
    if isinstance(cmd, ListUsers):
        return "\n".join(sorted(users))
    name = check_operator_name(cmd.name)
    if isinstance(cmd, Remove):
        if name not in users:
            raise ValueError(f"{cmd.file} has no user {name!r}")
        del users[name]
        save_users(cmd.file, users)
        return f"removed {name} from {cmd.file}"
    if name in users and not cmd.replace:
        raise ValueError(f"{cmd.file} already has {name!r}: pass --replace to set a new password")
    existed = name in users
    users[name] = hash_password(read_password())
    save_users(cmd.file, users)
    return f"{'new password for' if existed else 'added'} {name} in {cmd.file}"


def main(argv: list[str] | None = None) -> int:
    cmd = tyro.cli(Command, args=argv, description=__doc__)  # type: ignore[call-overload]
    try:
        out = run(cmd)
    except ValueError as exc:
        print(f"hiril.console.users: {exc}", file=sys.stderr)
        return 2
    if out:
        print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
