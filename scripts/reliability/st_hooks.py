"""Schemathesis hooks for scripts/reliability.sh: what no JSON Schema can say.

Every check runs on every case; these hooks only shape *positive* cases (the ones
Schemathesis promises are valid) so that they are valid for rules a schema cannot
express. Negative cases go out exactly as generated. The rules are those of
`src/model/validate.rs` (docs/model.md §7) and docs/api.md:

- Idempotency-Key is state, not shape: the same key with another body is 422 by
  contract (draft-ietf-httpapi-idempotency-key-header), and Hypothesis draws short
  keys ("0", "a") again and again. Each positive case is a new client request and
  gets a key of its own: the drawn key plus a unique suffix, within the spec's
  pattern and length.
- Cross-field rules of a plan request: `min <= max` of each range,
  `reserve_soc < max_soc`, `capacity_fade_ah < capacity_ah` and below the end of
  life (`end_of_life_fade` · `capacity_ah`, docs/model.md §3.5), unique group ids,
  each group's ΔS = k_v·distance_m within `max_soc − reserve_soc`, and in
  per-group mode `initial_soc − ΔS_1 >= reserve_soc` and `final_soc` in
  `[reserve_soc, max_soc]`. A positive body that breaks one is repaired the
  least way that satisfies it.
- Cross-field rules of a fleet request (docs/fleet.md §5): unique robot, charger
  and group ids, each robot's vehicle as a plan's with `initial_soc` and
  `final_soc` in `[reserve_soc, max_soc]` and its fade below its own end of life (its
  `degradation`'s, else the fleet's), each robot's and charger's `available_from_s` and
  every release in
  `[0, horizon_s)`, a group's `robots` naming known robots, each group drivable by
  an allowed robot, each robot able to use a charger, and groups × robots within
  the cap. Repaired the same way.
- A live robot (a plan's `robot`, a fleet robot's `live: true`) must be registered and
  heard over VDA 5050 (docs/service.md#robots), which is state, not shape: positive requests name
  none. A robot's registration (`PUT /robots/{id}`) gets an identity of its own per
  case (no two robots share one: 409 by contract), its vehicle repaired as a fleet
  robot's, without the `initial_soc` a registration never takes.
- A shift's robots must all be live (`POST /shifts`: every robot registered and heard),
  and its `starts_at` at most 60 s in the past: state and the clock, not shape. No
  positive `POST /shifts` can be valid without a robot heard over MQTT, so positive cases
  of it are not sent (`filter_case`); its negative cases are, and the shifts' routes are
  tested end to end with real robots in tests/service/shifts.rs.
- `notify.url` must name a target the server allows, which no schema can say:
  scripts/reliability.sh allows `http://127.0.0.1:9`, and a positive body's
  `notify.url` is pointed there.
"""

import itertools
import uuid

import schemathesis
from schemathesis import GenerationMode

_RUN = uuid.uuid4().hex[:12]
_COUNTER = itertools.count()
_VEHICLE = {
    "capacity_ah": 100.0,
    "nominal_voltage_v": 48.0,
    "energy_kwh_per_km": 0.1,
    "reserve_soc": 0.2,
    "max_soc": 1.0,
    "initial_soc": 0.8,
    "capacity_fade_ah": 0.0,
}


def _fresh_key(headers):
    for name in list(headers or {}):
        if name.lower() == "idempotency-key" and isinstance(headers[name], str):
            suffix = f"-{_RUN}-{next(_COUNTER)}"
            headers[name] = headers[name][: 255 - len(suffix)].rstrip() + suffix


def _get(v, name):
    return v.get(name, _VEHICLE[name])


def _k_v(v):
    denom = _get(v, "capacity_ah") * _get(v, "nominal_voltage_v")
    return float("inf") if denom == 0 else _get(v, "energy_kwh_per_km") / denom


WEBHOOK_TARGET = "http://127.0.0.1:9/hooks"


def _end_of_life_fade(body):
    d = body.get("degradation")
    eol = d.get("end_of_life_fade", 0.2) if isinstance(d, dict) else 0.2
    return eol if isinstance(eol, (int, float)) else 0.2


def _repair_life_left(v, eol):
    # A battery at or past its end of life has no life left to plan: 422 by contract.
    # A capacity so small that its end of life rounds to 0 Ah leaves no fade below it.
    if eol * _get(v, "capacity_ah") <= 0.0:
        v["capacity_ah"] = _VEHICLE["capacity_ah"]
    if _get(v, "capacity_fade_ah") >= eol * _get(v, "capacity_ah"):
        v["capacity_fade_ah"] = 0.0


def _repair_plan(body):
    if not isinstance(body, dict) or not isinstance(body.get("task_groups"), list):
        return
    body.pop("robot", None)
    if isinstance(body.get("notify"), dict):
        body["notify"]["url"] = WEBHOOK_TARGET
    v = body.setdefault("vehicle", {})
    for name in ("speed_mps", "c_rate"):
        r = v.get(name)
        if isinstance(r, dict) and r["min"] > r["max"]:
            r["min"], r["max"] = r["max"], r["min"]
    if _get(v, "reserve_soc") >= _get(v, "max_soc"):
        v["reserve_soc"], v["max_soc"] = 0.2, 1.0
    if _get(v, "capacity_fade_ah") >= _get(v, "capacity_ah"):
        v["capacity_fade_ah"] = 0.0
    groups = body["task_groups"]
    seen = set()
    for i, g in enumerate(groups):
        gid = g.get("id")
        if gid is None:
            continue
        n = 0
        while gid in seen:
            suffix = f"~{i}.{n}"
            gid, n = g["id"][: 64 - len(suffix)] + suffix, n + 1
        g["id"] = gid
        seen.add(gid)
    usable = _get(v, "max_soc") - _get(v, "reserve_soc")
    k_v = _k_v(v)
    if not (0.0 <= k_v < float("inf")) or k_v * 1.0 > usable:
        # Even one metre does not fit: the battery facts themselves are the problem.
        for name in ("capacity_ah", "nominal_voltage_v", "energy_kwh_per_km", "capacity_fade_ah"):
            v[name] = _VEHICLE[name]
        k_v = _k_v(v)
    _repair_life_left(v, _end_of_life_fade(body))
    for g in groups:
        if k_v * g["distance_m"] > usable:
            g["distance_m"] = 0.5 * usable / k_v
    if body.get("decisions") == "per_group" and groups:
        reserve, max_soc = _get(v, "reserve_soc"), _get(v, "max_soc")
        if _get(v, "initial_soc") - k_v * groups[0]["distance_m"] < reserve:
            v["initial_soc"] = max_soc
            if max_soc - k_v * groups[0]["distance_m"] < reserve:
                groups[0]["distance_m"] = 0.5 * usable / k_v
        end = v.get("final_soc")
        if end is None:
            end = _get(v, "initial_soc")
        if not (reserve <= end <= max_soc):
            v["final_soc"] = max_soc


def _unique(items, width=64):
    seen = set()
    for i, item in enumerate(items):
        gid = item.get("id")
        if not isinstance(gid, str):
            continue
        n = 0
        while gid in seen:
            suffix = f"~{i}.{n}"
            gid, n = item["id"][: width - len(suffix)] + suffix, n + 1
        item["id"] = gid
        seen.add(gid)


def _repair_vehicle(v, eol):
    for name in ("speed_mps", "c_rate"):
        r = v.get(name)
        if isinstance(r, dict) and r["min"] > r["max"]:
            r["min"], r["max"] = r["max"], r["min"]
    if _get(v, "reserve_soc") >= _get(v, "max_soc"):
        v["reserve_soc"], v["max_soc"] = 0.2, 1.0
    if _get(v, "capacity_fade_ah") >= _get(v, "capacity_ah"):
        v["capacity_fade_ah"] = 0.0
    k_v = _k_v(v)
    if not (0.0 <= k_v < float("inf")) or k_v * 1.0 > _get(v, "max_soc") - _get(v, "reserve_soc"):
        for name in ("capacity_ah", "nominal_voltage_v", "energy_kwh_per_km", "capacity_fade_ah"):
            v[name] = _VEHICLE[name]
    _repair_life_left(v, eol)
    reserve, max_soc = _get(v, "reserve_soc"), _get(v, "max_soc")
    if not (reserve <= _get(v, "initial_soc") <= max_soc):
        v["initial_soc"] = max_soc
    end = v.get("final_soc")
    if end is not None and not (reserve <= end <= max_soc):
        v["final_soc"] = max_soc


def _repair_fleet(body):
    if not isinstance(body, dict):
        return
    robots, chargers, groups = body.get("robots"), body.get("chargers"), body.get("task_groups")
    if not (isinstance(robots, list) and isinstance(chargers, list) and isinstance(groups, list)):
        return
    if isinstance(body.get("notify"), dict):
        body["notify"]["url"] = WEBHOOK_TARGET
    horizon = body.get("horizon_s", 1.0)
    del robots[max(1, 100_000 // max(1, len(groups))):]
    for i, g in enumerate(groups):
        g.setdefault("id", f"g{i + 1}")
    _unique(robots)
    _unique(chargers)
    _unique(groups)
    ids = [r.get("id") for r in robots]
    for r in robots:
        r.pop("live", None)
        v = r.setdefault("vehicle", {})
        # A robot's own degradation, when it has one, sets its end of life.
        own = r if isinstance(r.get("degradation"), dict) else body
        _repair_vehicle(v, _end_of_life_fade(own))
        if not (0.0 <= r.get("available_from_s", 0.0) < horizon):
            r["available_from_s"] = 0.0
        c_min = v.get("c_rate", {}).get("min", 0.5)
        if all(c.get("max_c_rate") is not None and c["max_c_rate"] < c_min for c in chargers):
            chargers[0]["max_c_rate"] = None
    for c in chargers:
        if not (0.0 <= c.get("available_from_s", 0.0) < horizon):
            c["available_from_s"] = 0.0
    for g in groups:
        if not (0.0 <= g.get("release_s", 0.0) < horizon):
            g["release_s"] = 0.0
        allowed = g.get("robots")
        if allowed is not None:
            allowed[:] = [k for k in allowed if k in ids] or [ids[0]]
        names = allowed if allowed is not None else ids
        reach = max(
            (_get(v, "max_soc") - _get(v, "reserve_soc")) / k if (k := _k_v(v)) > 0 else float("inf")
            for v in (r["vehicle"] for r in robots if r.get("id") in names)
        )
        if g["distance_m"] > reach:
            g["distance_m"] = 0.5 * reach


def _repair_robot(body):
    if not isinstance(body, dict):
        return
    identity = body.get("vda5050")
    if isinstance(identity, dict) and isinstance(identity.get("serial_number"), str):
        suffix = f"-{_RUN}-{next(_COUNTER)}"
        identity["serial_number"] = identity["serial_number"][: 128 - len(suffix)] + suffix
    v = body.get("vehicle")
    if isinstance(v, dict):
        _repair_vehicle(v, 1.0)
        v.pop("initial_soc", None)


@schemathesis.hook
def filter_case(context, case):
    # An example case (no generation meta) is a positive one too.
    positive = case.meta is None or case.meta.generation.mode == GenerationMode.POSITIVE
    return not (positive and case.operation.method.upper() == "POST"
                and case.operation.path == "/shifts")


@schemathesis.hook
def map_case(context, case):
    if case.meta is None or case.meta.generation.mode != GenerationMode.POSITIVE:
        return case
    _fresh_key(case.headers)
    if case.operation.method.upper() == "POST" and case.operation.path == "/plans":
        _repair_plan(case.body)
    if case.operation.method.upper() == "POST" and case.operation.path == "/fleet-plans":
        _repair_fleet(case.body)
    if case.operation.method.upper() == "PUT" and case.operation.path == "/robots/{id}":
        _repair_robot(case.body)
    return case
