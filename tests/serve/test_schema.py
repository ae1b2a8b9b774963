"""schemathesis against the served /openapi.json: every operation, a bounded number of
generated requests each (valid and invalid data), with an admin token and without one:
no 5xx, and every response as the schema documents it (status, content type, body,
headers)."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import pytest
from serving import Server

schemathesis = pytest.importorskip("schemathesis")

from hypothesis import HealthCheck, Phase, given, settings  # noqa: E402
from schemathesis.checks import not_a_server_error  # noqa: E402
from schemathesis.generation import GenerationMode  # noqa: E402
from schemathesis.specs.openapi.checks import (  # noqa: E402
    content_type_conformance,
    response_headers_conformance,
    response_schema_conformance,
    status_code_conformance,
)

CHECKS = [
    not_a_server_error,
    status_code_conformance,
    content_type_conformance,
    response_schema_conformance,
    response_headers_conformance,
]
EXAMPLES = 6  # per operation, mode and token: 12 operations x 2 x 2 x 6 requests


def test_generated_requests_get_no_server_error_and_documented_answers(
    server: Server, tmp_path: Path
) -> None:
    read = {"Authorization": f"Bearer {server.tokens['read']}"}
    schema = schemathesis.openapi.from_url(server.url + "/openapi.json", headers=read)
    assert json.loads(server.request("GET", "/openapi.json", token=server.tokens["read"])[2])
    operations = [result.ok() for result in schema.get_all_operations()]
    assert len(operations) == 12
    calls: list[int] = []

    def run(operation: object, mode: GenerationMode, headers: dict[str, str]) -> None:
        @settings(
            max_examples=EXAMPLES,
            deadline=None,
            database=None,
            derandomize=True,
            phases=[Phase.explicit, Phase.generate],
            suppress_health_check=list(HealthCheck),
        )
        @given(case=operation.as_strategy(generation_mode=mode))  # type: ignore[attr-defined]
        def call(case: object) -> None:
            response = case.call_and_validate(  # type: ignore[attr-defined]
                base_url=server.url, headers=headers, checks=CHECKS, timeout=30
            )
            calls.append(response.status_code)

        call()

    for operation in operations:
        for mode in (GenerationMode.POSITIVE, GenerationMode.NEGATIVE):
            for token in (server.tokens["admin"], None):
                run(operation, mode, {} if token is None else {"Authorization": f"Bearer {token}"})
    assert len(calls) >= len(operations) * 4  # at least one request each
    seen = {code // 100 * 100 if code != 401 else 401 for code in calls}
    assert {200, 401, 400} <= seen, sorted(Counter(calls).items())  # 400: 4xx but 401
    # The server is still well.
    assert server.request("GET", "/v1/health", token=server.tokens["read"])[0] == 200
