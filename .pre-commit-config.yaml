# pre-commit install  (pip install pre-commit): ruff check and ruff format on every commit,
# with the rules of pyproject.toml [tool.ruff].
repos:
  - repo: https://github.com/astral-sh/ruff-pre-commit
    rev: v0.8.4
    hooks:
      - id: ruff
        args: [--fix]
      - id: ruff-format
