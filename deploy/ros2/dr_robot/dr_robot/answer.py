"""A robot's answer, signed with the robot's own key: the only thing push and status believe.

Each answer names the robot, the nonce of the request it answers (fresh per request,
so an old answer cannot be replayed), what became of the offered bundle, and what
the robot runs (version, sha256, since when) with its last refusal. The robot signs
the exact bytes of the answer's JSON; on the wire the sealed answer is
``{"answer": "<that JSON>", "signature": "<hex>"}``. A third node on the domain can
send an answer too, but not one that verifies with the robot's public key.
"""
from __future__ import annotations

import datetime as _dt
import json
import re
from dataclasses import asdict, dataclass, fields

from .signing import key_id, normalise_key, verifies

STATES = ("accepted", "rejected", "report")  # "report": an answer to a status request
NONCE = re.compile(r"[0-9a-f]{32,64}")
MAX_SEALED = 64 * 1024  # characters: an answer is about 1 KB, its reasons bounded below
MAX_REASON = 2000


class AnswerError(Exception):
    """An answer push or status does not believe; the message says why."""


def utc_now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


@dataclass(frozen=True)
class Answer:
    robot: str
    nonce: str
    state: str
    bundle_id: str = ""  # sha256 of the archive offered ("" for a report)
    reason: str = ""
    version: int | None = None  # the offered bundle's version, where it could be read
    running: dict | None = None  # {"version", "sha256", "since", "model"}; None: no policy
    last_refusal: dict | None = None  # {"at", "bundle_id", "version", "reason"}
    at: str = ""  # the robot's clock (UTC) when it answered
    key_id: str = ""  # the robot's key


def seal(answer: Answer, private_key) -> str:
    """The answer as sent: its JSON and the robot's signature over those bytes."""
    text = json.dumps(asdict(answer), sort_keys=True, ensure_ascii=True)
    return json.dumps({"answer": text, "signature": private_key.sign(text.encode()).hex()})


def open_sealed(sealed: str, robot: str, public_hex: str, nonce: str) -> Answer:
    """The answer in ``sealed`` if ``robot`` signed it (``public_hex``) for the
    request ``nonce``; else AnswerError."""
    if not isinstance(sealed, str) or len(sealed) > MAX_SEALED:
        raise AnswerError("an answer that is not a sealed answer (wrong type or over 64 KiB)")
    try:
        outer = json.loads(sealed)
        text, signature = outer["answer"], bytes.fromhex(outer["signature"])
        if not isinstance(text, str):
            raise TypeError("answer is not a string")
    except (ValueError, TypeError, KeyError, AttributeError) as e:
        raise AnswerError(f"an answer that is not a sealed answer ({type(e).__name__})") from None
    if not verifies(normalise_key(public_hex), signature, text.encode()):
        raise AnswerError(f"an answer not signed by {robot}'s key {key_id(normalise_key(public_hex))}: "
                          f"another node on the domain answers for {robot}")
    try:
        data = json.loads(text)
        answer = Answer(**{f.name: data[f.name] for f in fields(Answer)})
    except (ValueError, TypeError, KeyError) as e:
        raise AnswerError(f"a signed answer of {robot} that does not parse ({type(e).__name__}: {e})") from None
    if answer.robot != robot:
        raise AnswerError(f"an answer signed by {robot}'s key that names robot {answer.robot!r}")
    if answer.nonce != nonce:
        raise AnswerError(f"a signed answer of {robot} to another request (a replay: its nonce is not this one's)")
    if answer.state not in STATES:
        raise AnswerError(f"a signed answer of {robot} with state {answer.state!r}")
    return answer


def clean_nonce(nonce) -> str:
    """The request's nonce if it is one (32 to 64 lower-case hex digits), else ''."""
    return nonce if isinstance(nonce, str) and NONCE.fullmatch(nonce) else ""


def short_reason(reason: str) -> str:
    return reason if len(reason) <= MAX_REASON else reason[:MAX_REASON] + "..."
