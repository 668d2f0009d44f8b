"""(module map: see limen/__init__.py)"""
