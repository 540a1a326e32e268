#!/usr/bin/env python3
"""Reads a Prometheus /metrics endpoint with an independent parser.

    python3 scripts/prom_metrics.py http://127.0.0.1:9464/metrics

Fetches the URL (urllib), checks that the Content-Type is the Prometheus text format
0.0.4, parses the body with prometheus_client's text parser
(prometheus_client.parser.text_string_to_metric_families) and prints one JSON object:
{"families": [{"name", "type", "samples": [{"name", "labels", "value"}]}]}. Exits 1,
naming the problem, when the endpoint cannot be read or the text does not parse. The
cloud's metrics test (cloud/tests/metrics.rs) runs it.
"""
import json
import sys
import urllib.request

from prometheus_client.parser import text_string_to_metric_families


def main() -> int:
    if len(sys.argv) != 2:
        print(__doc__, file=sys.stderr)
        return 2
    with urllib.request.urlopen(sys.argv[1], timeout=10) as resp:
        kind = resp.headers.get("Content-Type", "")
        body = resp.read().decode("utf-8")
    if not kind.startswith("text/plain") or "version=0.0.4" not in kind:
        print(f"not the Prometheus text format 0.0.4: Content-Type {kind!r}", file=sys.stderr)
        return 1
    families = []
    for fam in text_string_to_metric_families(body):
        families.append({
            "name": fam.name,
            "type": fam.type,
            "samples": [
                {"name": s.name, "labels": dict(sorted(s.labels.items())), "value": s.value}
                for s in fam.samples
            ],
        })
    print(json.dumps({"families": families}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
