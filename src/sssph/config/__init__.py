"""Case files: the schema (dataclasses with key metadata), validation, loading,
``--set`` overrides, the built-in cases and the generated case reference."""
