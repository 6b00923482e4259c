"""Validates openapi/openapi.json as OpenAPI 3.1 (openapi-spec-validator).

Usage: python .ci/validate_openapi.py [path]. Exits non-zero, listing every
error, when the document is invalid (a dangling $ref included).
"""

import json
import sys

from openapi_spec_validator import OpenAPIV31SpecValidator


def main() -> int:
    path = sys.argv[1] if len(sys.argv) > 1 else "openapi/openapi.json"
    with open(path, encoding="utf-8") as f:
        spec = json.load(f)
    if not str(spec.get("openapi", "")).startswith("3.1"):
        print(f"{path}: not OpenAPI 3.1 (openapi = {spec.get('openapi')!r})")
        return 1
    try:
        errors = list(OpenAPIV31SpecValidator(spec).iter_errors())
    except Exception as e:  # a $ref to nowhere raises instead of yielding
        print(f"{path}: cannot be validated: {e.__class__.__name__}: {e}"[:2000])
        return 1
    for e in errors:
        where = "/".join(str(p) for p in e.absolute_path)
        print(f"{path}: {where}: {e.message}"[:500])
    if errors:
        print(f"{path}: {len(errors)} error(s)")
        return 1
    print(f"{path}: valid OpenAPI {spec['openapi']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
