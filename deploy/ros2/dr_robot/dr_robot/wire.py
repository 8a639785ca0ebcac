"""The two services of a robot's policy node, in standard ``rcl_interfaces`` types.

``/<robot>/dr_policy/load_bundle`` (``rcl_interfaces/srv/SetParametersAtomically``):
the request's parameters are ``nonce`` (string: 32-64 lower-case hex digits, fresh per
request) and ``archive`` (string: the bundle's zip archive, base64); the response's
``result.successful`` says whether the robot accepted it and ``result.reason`` holds
the robot's sealed answer (``answer.seal``).

``/<robot>/dr_policy/status`` (``rcl_interfaces/srv/GetParameters``): the request's
``names`` is ``[nonce]``; the response's ``values`` is one string value, the sealed
report (what the robot runs, since when, its last refusal).

Only what the sealed answer says counts: ``successful`` is a convenience for tools
that do not check signatures.
"""
from __future__ import annotations

import base64
import binascii

from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue, SetParametersResult
from rcl_interfaces.srv import GetParameters, SetParametersAtomically

from .bundle import MAX_ARCHIVE

LoadBundle, Status = SetParametersAtomically, GetParameters  # the two services' types
MAX_ENCODED = 4 * -(-MAX_ARCHIVE // 3)  # base64 characters of the largest archive


class WireError(Exception):
    """A request that is not one; the message says why."""


def _string(value: str) -> ParameterValue:
    return ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value)


def load_request(archive: bytes, nonce: str) -> SetParametersAtomically.Request:
    return SetParametersAtomically.Request(parameters=[
        Parameter(name="nonce", value=_string(nonce)),
        Parameter(name="archive", value=_string(base64.b64encode(archive).decode("ascii")))])


def load_nonce(request) -> str:
    """The nonce a load request names ('' if none)."""
    nonce = next((p.value for p in request.parameters if p.name == "nonce"), None)
    return nonce.string_value if nonce is not None and nonce.type == ParameterType.PARAMETER_STRING else ""


def load_archive(request) -> bytes:
    """The archive of a load request; WireError naming what is wrong. The size is
    checked before anything is decoded."""
    archive = next((p.value for p in request.parameters if p.name == "archive"), None)
    if archive is None or archive.type != ParameterType.PARAMETER_STRING:
        raise WireError("the request has no string parameter 'archive' (the bundle's zip archive, base64)")
    text = archive.string_value
    if len(text) > MAX_ENCODED:
        raise WireError(f"a {len(text)}-character archive, over the {MAX_ARCHIVE}-byte bound of an archive")
    try:
        return base64.b64decode(text, validate=True)
    except (binascii.Error, ValueError) as e:
        raise WireError(f"the archive parameter is not base64 ({e})") from None


def load_response(sealed: str, accepted: bool) -> SetParametersAtomically.Response:
    return SetParametersAtomically.Response(result=SetParametersResult(successful=accepted, reason=sealed))


def sealed_of_load(response) -> str:
    return response.result.reason


def status_request(nonce: str) -> GetParameters.Request:
    return GetParameters.Request(names=[nonce])


def read_status_request(request) -> str:
    return request.names[0] if len(request.names) == 1 else ""


def status_response(sealed: str) -> GetParameters.Response:
    return GetParameters.Response(values=[_string(sealed)])


def sealed_of_status(response) -> str:
    values = response.values
    return values[0].string_value if len(values) == 1 and values[0].type == ParameterType.PARAMETER_STRING else ""
