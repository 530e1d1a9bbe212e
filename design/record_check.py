"""Checks of a design.json record before it is used again (`design sensitivity`).

design.json is written by `design run`, but it is a text file a person can edit or
truncate; a map of Z drawn from a record with a negative tube length or an infinite
pulse would be a wrong picture or a traceback. `check_record` names the first field
that cannot be used, as ``tubes[2].length_cm`` style paths, in one line.
"""

from __future__ import annotations

import math

from design.results_io import SCHEMA, SCHEMA_VERSION

__all__ = ["RecordError", "check_record"]


class RecordError(ValueError):
    """A design record that cannot be used; the message names the field."""


def _number(value, where: str, *, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise RecordError(f"`{where}` must be a finite number, got {value!r}")
    if positive and not value > 0:
        raise RecordError(f"`{where}` must be > 0, got {value!r}")
    if not positive and value < 0:
        raise RecordError(f"`{where}` must be >= 0, got {value!r}")
    return float(value)


def _list(value, where: str, n: int | None = None) -> list:
    if not isinstance(value, list):
        raise RecordError(f"`{where}` must be a list, got {type(value).__name__}")
    if not value:
        raise RecordError(f"`{where}` must not be empty")
    if n is not None and len(value) != n:
        raise RecordError(f"`{where}` must have {n} entries (one per actuator), got {len(value)}")
    return value


def _table(value, where: str) -> dict:
    if not isinstance(value, dict):
        raise RecordError(f"`{where}` must be a JSON object, got {type(value).__name__}")
    return value


def _field(table: dict, key: str, where: str = ""):
    """``table[key]``, or `RecordError` naming the table (``where``; "" is design.json
    itself) when it has no such key."""
    if key not in table:
        raise RecordError(f"{'`' + where + '`' if where else 'design.json'} has no `{key}`")
    return table[key]


def _actuators(value, where: str) -> int:
    acts = _list(value, where)
    for i, a in enumerate(acts):
        a = _table(a, f"{where}[{i}]")
        for key in ("target_K", "target_T"):
            _number(_field(a, key, f"{where}[{i}]"), f"{where}[{i}].{key}", positive=True)
    return len(acts)


def _pulse(rec: dict, prefix: str) -> None:
    for key in ("p_input_kPa", "t_input_s"):
        _number(_field(rec, key, prefix.rstrip(".")), f"{prefix}{key}")


def check_record(rec: dict, *, response: int = 0) -> None:
    """Raise `RecordError` unless ``rec`` has what `design_from_record` reads, with
    usable values: the schema, one target per actuator, a tube into each actuator with
    a positive radius and a positive length (physical mode) or xi (paper mode), a
    thickness per actuator, and a finite, non-negative input pulse (of target
    ``response`` for a two-target design)."""
    rec = _table(rec, "design.json")
    if rec.get("schema") != SCHEMA:
        raise RecordError(f"`schema` must be {SCHEMA!r}, got {rec.get('schema')!r}")
    version = rec.get("schema_version")
    if not (isinstance(version, str) and version.split(".")[0] == SCHEMA_VERSION.split(".")[0]):
        raise RecordError(f"`schema_version` must be {SCHEMA_VERSION.split('.')[0]}.x, got {version!r}")
    if not isinstance(rec.get("name"), str):
        raise RecordError(f"`name` must be a string, got {rec.get('name')!r}")
    mode = rec.get("mode", "paper")
    if mode not in ("paper", "physical"):
        raise RecordError(f"`mode` must be 'paper' or 'physical', got {mode!r}")
    if "responses" in rec:
        responses = _list(rec["responses"], "responses")
        if len(responses) != 2:
            raise RecordError(f"`responses` must have 2 entries (a two-target design), got {len(responses)}")
        n = None
        for k, r in enumerate(responses):
            r = _table(r, f"responses[{k}]")
            m = _actuators(_field(r, "actuators", f"responses[{k}]"), f"responses[{k}].actuators")
            if n is not None and m != n:
                raise RecordError("`responses[0].actuators` and `responses[1].actuators` differ in length")
            n = m
        _pulse(responses[response], f"responses[{response}].")
    else:
        n = _actuators(_field(rec, "actuators"), "actuators")
        _pulse(rec, "")
    for i, t in enumerate(_list(_field(rec, "thickness_mm"), "thickness_mm", n)):
        _number(t, f"thickness_mm[{i}]", positive=True)
    tubes = _list(_field(rec, "tubes"), "tubes", n)
    size = "xi" if mode == "paper" else "length_cm"
    into = set()
    for i, tube in enumerate(tubes):
        tube = _table(tube, f"tubes[{i}]")
        for key in ("from", "to", "radius_mm", size):
            _field(tube, key, f"tubes[{i}]")
        for key in ("from", "to"):
            if not isinstance(tube[key], str):
                raise RecordError(f"`tubes[{i}].{key}` must be a node name, got {tube[key]!r}")
        _number(tube["radius_mm"], f"tubes[{i}].radius_mm", positive=True)
        _number(tube[size], f"tubes[{i}].{size}", positive=True)
        into.add(tube["to"])
    names = {f"a{i + 1}" for i in range(n)}
    if into != names:
        raise RecordError(f"`tubes` must lead one tube into each of {', '.join(sorted(names))}; "
                          f"they lead into {', '.join(sorted(map(str, into)))}")
    if "tau_weight" in rec:
        _number(rec["tau_weight"], "tau_weight")
