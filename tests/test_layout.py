"""The package layout (docs/architecture.md): the one-call API's names stay plain functions whatever
is imported, and every module keeps to one job's size. The layers themselves are import-linter's
contracts (pyproject.toml), which make test runs."""

from __future__ import annotations

import ast
import importlib
import inspect
import pkgutil

from conftest import ROOT

import coordplan

#: The longest module without a stated reason [lines] (issue 26: "about 600").
MAX_MODULE_LINES = 600
#: How a longer module says why, in its docstring.
LENGTH_REASON = "Length:"


def test_api_names_are_functions_after_every_subpackage_is_imported() -> None:
    # A subpackage named like an API function (coordplan.validate, coordplan.plan) would replace the
    # function as the package's attribute once imported; importing them all must leave the API as is.
    for m in pkgutil.walk_packages(coordplan.__path__, "coordplan."):
        if not m.name.endswith("__main__"):
            importlib.import_module(m.name)
    for name in ("plan", "validate", "load_plan", "batch", "study"):
        assert inspect.isfunction(getattr(coordplan, name)), name
    assert coordplan.plan.__module__ == "coordplan.api"


def test_no_module_past_one_jobs_size_without_a_reason() -> None:
    long = []
    for path in sorted((ROOT / "coordplan").rglob("*.py")):
        text = path.read_text()
        n = text.count("\n")
        doc = ast.get_docstring(ast.parse(text)) or ""
        if n > MAX_MODULE_LINES and LENGTH_REASON not in doc:
            long.append(f"{path.relative_to(ROOT)}: {n} lines")
    assert not long, long


def test_the_readme_lists_every_page_of_docs() -> None:
    readme = (ROOT / "README.md").read_text()
    missing = [p.name for p in sorted((ROOT / "docs").glob("*.md")) if f"docs/{p.name}" not in readme]
    assert not missing, missing
