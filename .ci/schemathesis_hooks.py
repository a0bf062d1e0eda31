"""A check of .ci/schemathesis.sh: schema-valid input is never rejected for a reason the
OpenAPI document could have stated.

The document states every field's range, type, length and enum, so a request that follows
it must not get `invalid_value` (a value out of its range), `invalid_field` (a body of the
wrong shape) or `invalid_parameter` (a bad query parameter). Some rules a JSON Schema
cannot state: at least two *distinct* waypoints, a physics rate that is a whole multiple of
the control rate, bounds whose lower corner is below the upper one, one segment time per
segment, a plan within the service's duration and simulated-time caps, a rate that gives a
plan at most 200 000 samples, a `plan_id` that names a stored plan. The server answers
those with the codes `invalid_combination` and `not_found`, and .ci/schemathesis.toml
allows their statuses for schema-valid input on the operations where they apply. This check
makes sure that nothing else hides behind those statuses.
"""

import schemathesis

# Error codes for rules across fields (or against stored state) that no schema can state:
# a stored plan of degree 9 or more cannot be exported to the Crazyflie
# (`unsupported_degree`), nor one whose coefficients float32 cannot hold
# (`not_representable`).
RULES_NO_SCHEMA_CAN_STATE = {
    "invalid_combination",
    "not_found",
    # in a world: no path keeps the margin, or the trajectory cannot be made to
    "no_route",
    "unsafe_trajectory",
    "unsupported_degree",
    "not_representable",
}


@schemathesis.check
def schema_valid_input_meets_only_unstatable_rules(ctx, response, case):
    meta = case.meta
    if meta is None or not meta.generation.mode.is_positive:
        return None
    if response.status_code not in (400, 422):
        return None
    try:
        code = response.json()["error"]["code"]
    except Exception:  # the shape of the body is response_schema_conformance's business
        return None
    if code not in RULES_NO_SCHEMA_CAN_STATE:
        raise AssertionError(
            f"Schema-valid input rejected with {response.status_code} {code!r}: the "
            "OpenAPI document and the server's validation disagree about a field "
            f"({response.text})"
        )
    return None
