"""coordplan's version (plan.json's ``coordplan_version``; pyproject.toml's ``version`` says the same)."""

__version__ = "0.1.0"
