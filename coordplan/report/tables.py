"""Markdown tables (tabulate's pipe format) for the benchmark summaries and docs."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from tabulate import tabulate


def markdown_table(head: Sequence[str], rows: Sequence[Sequence[Any]]) -> list[str]:
    """A Markdown (pipe) table as lines; cells as given (numbers formatted by the caller), short
    rows padded with empty cells (a refusal's message in the first free cell); a ``|`` inside a cell
    is escaped.

    Args:
        head: Column titles, with their units.
        rows: One sequence of cells per row.
    """
    width = len(head)
    body = [[str(c).replace("|", "\\|") for c in r] + [""] * (width - len(r)) for r in rows]
    return tabulate(body, headers=list(head), tablefmt="pipe", disable_numparse=True).splitlines()


__all__ = ["markdown_table"]
