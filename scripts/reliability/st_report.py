"""Judge a schemathesis run of scripts/reliability.sh from its machine-readable reports.

Usage: st_report.py EXIT_CODE JUNIT_XML NDJSON

The run passes when schemathesis found nothing, or when every finding is the one
tolerated one (docs/reliability.md, "ST202"): a schema-valid `POST /plans` answered
422 "Idempotency-Key reused", because schemathesis sent a key it had used before with
another body, which the IETF Idempotency-Key draft says to refuse with 422; or a
schema-valid `POST /shifts` (an example case, which the hooks' `filter_case` does not
reach) answered 422 only for a shift's rules of state and clock: its robots must be
registered and heard over VDA 5050, its `starts_at` at most 60 s past. Those
findings are printed and counted. Anything else fails the run: any other check or
code, ST202 on any other answer, a check that errored, a non-fatal or fatal engine
error, an interrupted or incomplete run, a report that is missing or unreadable, or a
non-zero exit that the reports do not explain.

Two reports, read with the standard library only:
- JUnit XML (`--report junit`): every `<failure message="CODES">` and `<error>` of
  every test case. Its `message` attribute is the comma-separated failure codes.
- NDJSON events (`--report ndjson`): every check of every case, with the failing
  check's name, its failure's code and operation, the case's method and path
  template, its parent case, and the recorded responses. JUnit names a stateful
  finding only as "Stateful tests", so this is where the operations come from.
Each finding in JUnit must be accounted for by the NDJSON events.
"""

import base64
import json
import sys
import xml.etree.ElementTree as ET

DEVIATION_CODE = "ST202"
DEVIATION_STATUS = 422
DEVIATION_TITLE = "Idempotency-Key reused"


def junit_findings(path):
    """(failure codes, error texts) of every test case in a JUnit XML report."""
    codes, errors = [], []
    for case in ET.parse(path).getroot().iter("testcase"):
        name = case.get("name", "?")
        for failure in case.iter("failure"):
            listed = [c.strip() for c in (failure.get("message") or "").split(",") if c.strip()]
            # A failure without codes is a status-only failure: never the deviation.
            codes.extend((name, c) for c in listed or ["<no code>"])
        for error in case.iter("error"):
            errors.append(f"{name}: {(error.text or error.get('message') or '').strip()[:2000]}")
    return codes, errors


def body_json(interaction):
    """The recorded response body of an interaction as JSON, or None."""
    content = ((interaction or {}).get("response") or {}).get("content")
    if isinstance(content, dict) and "$base64" in content:
        content = base64.b64decode(content["$base64"]).decode("utf-8", "replace")
    try:
        return json.loads(content) if isinstance(content, str) else None
    except ValueError:
        return None


def status_code(interaction):
    return ((interaction or {}).get("response") or {}).get("status_code")


def deviation(recorder, case_id, check):
    """A description of the tolerated finding if this failing check is it, else None."""
    failure = (check.get("failure_info") or {}).get("failure") or {}
    if failure.get("code") != DEVIATION_CODE:
        return None
    cases, interactions = recorder.get("cases", {}), recorder.get("interactions", {})
    value = (cases.get(case_id) or {}).get("value") or {}
    interaction = interactions.get(case_id)
    body = body_json(interaction)
    if (
        value.get("method") == "POST"
        and value.get("path") == "/plans"
        and status_code(interaction) == DEVIATION_STATUS
        and isinstance(body, dict)
        and body.get("title") == DEVIATION_TITLE
    ):
        return (f"case {case_id}: {check.get('name')} on POST /plans → "
                f"{DEVIATION_STATUS} {DEVIATION_TITLE}")
    if (
        value.get("method") == "POST"
        and value.get("path") == "/shifts"
        and status_code(interaction) == DEVIATION_STATUS
        and isinstance(body, dict)
        and body.get("errors")
        and all(state_rule(e) for e in body["errors"])
    ):
        return (f"case {case_id}: {check.get('name')} on POST /shifts → {DEVIATION_STATUS}: "
                "its robots are not heard over VDA 5050 (or its starts_at is past)")
    return None


def state_rule(error):
    """Whether a 422's field error is one of a shift's rules of state and clock, which no
    generated body can satisfy: a robot that is not live, not registered or not heard
    (`robots[k]`, `robots[k].live`), or `starts_at` more than 60 s in the past."""
    field = (error or {}).get("field") or ""
    if field == "starts_at":
        return "in the past" in (error.get("message") or "")
    if field.startswith("robots[") and field.endswith("]"):
        return "is not registered" in (error.get("message") or "") or \
            "is not usable" in (error.get("message") or "")
    return field.startswith("robots[") and field.endswith("].live")


def describe(label, case_id, recorder, check):
    failure = (check.get("failure_info") or {}).get("failure") or {}
    value = (recorder.get("cases", {}).get(case_id) or {}).get("value") or {}
    answered = status_code(recorder.get("interactions", {}).get(case_id))
    return (
        f"{label}: check {check.get('name')} {check.get('status')}"
        f" ({failure.get('code', '-')} {failure.get('title', '')}) on case {case_id}"
        f" {value.get('method', '?')} {value.get('path', '?')} → {answered}:"
        f" {(failure.get('message') or '').strip()[:1000]}"
    )


def ndjson_findings(path):
    """(deviations, other findings, whether the engine finished) from NDJSON events."""
    deviations, others, finished = [], [], False
    with open(path, encoding="utf-8") as f:
        for line_no, line in enumerate(f, 1):
            if not line.strip():
                continue
            event = json.loads(line)
            if not isinstance(event, dict) or len(event) != 1:
                others.append(f"line {line_no}: not a single event: {line[:200]}")
                continue
            (kind, data), = event.items()
            if kind == "EngineFinished":
                finished = True
            elif kind in ("NonFatalError", "FatalError", "Interrupted"):
                others.append(f"{kind}: {json.dumps(data)[:2000]}")
            elif kind == "ScenarioFinished":
                recorder = data.get("recorder") or {}
                label = recorder.get("label", "?")
                for case_id, checks in (recorder.get("checks") or {}).items():
                    for check in checks:
                        if check.get("status") == "success":
                            continue
                        found = deviation(recorder, case_id, check)
                        if found:
                            deviations.append(found)
                        else:
                            others.append(describe(label, case_id, recorder, check))
    return deviations, others, finished


def main(exit_code, junit, ndjson):
    problems = []
    try:
        codes, errors = junit_findings(junit)
        deviations, others, finished = ndjson_findings(ndjson)
    except (OSError, ValueError, ET.ParseError) as e:
        print(f"reliability: cannot read the schemathesis reports: {e}", file=sys.stderr)
        return 1
    problems += others
    problems += [f"JUnit error: {e}" for e in errors]
    problems += [f"JUnit failure {code} in {name}" for name, code in codes if code != DEVIATION_CODE]
    if any(code == DEVIATION_CODE for _, code in codes) and not deviations:
        problems.append(f"JUnit lists {DEVIATION_CODE}, but no finding of it is the tolerated one")
    if not finished:
        problems.append("the NDJSON events end without EngineFinished: the run did not complete")
    if exit_code != 0 and not (problems or deviations):
        problems.append(f"schemathesis exited {exit_code}, and the reports show no finding")

    if deviations:
        print(f"!! reliability: {len(deviations)} finding(s) of the tolerated {DEVIATION_CODE} "
              f"(a POST /plans answered {DEVIATION_STATUS} {DEVIATION_TITLE}, as the IETF "
              "Idempotency-Key draft asks, or a POST /shifts refused for its robots' state; "
              "docs/reliability.md):")
        for d in deviations:
            print(f"!!   {d}")
    if problems:
        print(f"reliability: schemathesis FAILED, {len(problems)} finding(s) besides the "
              f"tolerated {DEVIATION_CODE}:", file=sys.stderr)
        for p in problems:
            print(f"  - {p}", file=sys.stderr)
        return 1
    print(f"reliability: schemathesis passed: no finding besides {len(deviations)} tolerated "
          f"{DEVIATION_CODE} finding(s)")
    return 0


if __name__ == "__main__":
    if len(sys.argv) != 4:
        sys.exit(__doc__)
    sys.exit(main(int(sys.argv[1]), sys.argv[2], sys.argv[3]))
