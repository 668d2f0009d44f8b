"""Task definitions, one module per task, installed as the package ``limen_tasks``
(pyproject.toml maps this folder to that name). Modules starting with '_' are helpers."""
