# pre-commit hooks (pre-commit install): ruff and mypy from the project's own venv (make venv), so no hook
# is fetched from the network and the versions are those make lint and make typecheck use. CI does not run
# pre-commit; it runs make lint and make typecheck (.ci/run).
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff check
        entry: .venv/bin/ruff check
        language: system
        types: [python]
      - id: mypy
        name: mypy (soarbench)
        # the whole package, as make typecheck checks it: the [tool.mypy] packages, not the staged files
        entry: .venv/bin/mypy
        language: system
        types: [python]
        pass_filenames: false
