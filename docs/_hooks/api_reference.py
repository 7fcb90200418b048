"""mkdocs hook: the API reference page lists every name ``scara_cosim`` exports.

``docs/reference/api.md`` holds the marker ``<!-- api-reference -->``; this hook replaces it with one
mkdocstrings block (``::: module.name``) per exported name, grouped by the module that defines it.
The names come from the INSTALLED package (``pip install -e .`` makes ``orchestrator/`` importable as
``scara_cosim``), so a new export appears in the reference without editing the page.
"""
from __future__ import annotations

import importlib
from collections import defaultdict

MARKER = "<!-- api-reference -->"
GROUPS = {
    "scara_cosim.api.runs": "Scenarios and runs",
    "scara_cosim.system.scenario": "Scenarios and runs",
    "scara_cosim.errors": "Errors",
    "scara_cosim.api.result": "Results",
    "scara_cosim.api.studies": "Analysis, sweeps and the thesis' table",
    "scara_cosim.api.reports": "Reports and tables",
    "scara_cosim.api.robustness": "Studies",
    "scara_cosim.api.interop": "Interop",
    "scara_cosim.api.identification": "Identification",
}


def _blocks() -> str:
    pkg = importlib.import_module("scara_cosim")
    groups: dict = defaultdict(list)
    for name in pkg.__all__:
        if name.startswith("__"):
            continue
        module = getattr(getattr(pkg, name), "__module__", "scara_cosim.api")
        groups[GROUPS.get(module, "Other")].append(f"::: {module}.{name}")
    order = list(dict.fromkeys(GROUPS.values())) + ["Other"]
    return "\n\n".join(f"## {title}\n\n" + "\n\n".join(groups[title]) for title in order if groups[title])


def on_page_markdown(markdown: str, page, config, files) -> str:
    if MARKER in markdown:
        return markdown.replace(MARKER, _blocks())
    return markdown
