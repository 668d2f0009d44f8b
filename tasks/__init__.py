"""Task definitions, one module per task. Modules starting with '_' are helpers."""
