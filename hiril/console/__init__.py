"""The operator console for people: ``python -m hiril.console`` (docs/console.md)."""
