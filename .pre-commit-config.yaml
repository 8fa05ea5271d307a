# pre-commit install   # then ruff and mypy run on every commit, as in .ci/run
repos:
  - repo: https://github.com/astral-sh/ruff-pre-commit
    rev: v0.17.7  # the ruff pinned in pyproject.toml's test extra
    hooks:
      - id: ruff-check
  - repo: local
    hooks:
      # mypy from the active environment (pip install -e ".[test]"), so it sees the project's
      # installed dependencies; it checks what [tool.mypy] lists, not only the staged files
      - id: mypy
        name: mypy
        entry: mypy
        language: system
        types: [python]
        pass_filenames: false
