# `pip install pre-commit && pre-commit install` runs the same checks as .ci/run before every commit.
repos:
  - repo: https://github.com/astral-sh/ruff-pre-commit
    rev: v0.17.8
    hooks:
      - id: ruff-check
      - id: ruff-format
  - repo: local
    hooks:
      - id: mypy
        name: mypy (strict on data, world, fisheye)
        entry: python -m mypy
        language: system
        pass_filenames: false
        types: [python]
