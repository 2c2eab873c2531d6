"""Case files: the schema (:mod:`.schema`, dataclasses with key metadata), its one
validator and the rules between keys (:mod:`.validate`), loading with ``--set`` overrides
and the built-in cases (:mod:`.load`), and the generated case reference
(:mod:`.reference`)."""

from sssph.config.load import (
    EXCLUSIVE_KEYS,
    apply_overrides,
    builtin_cases,
    case_from_dict,
    load_case,
    parse_override,
)
from sssph.config.schema import (
    METHODS,
    OUTPUT_FORMATS,
    SIDES,
    BoundarySet,
    BoundarySpec,
    Case,
    ChaosSpec,
    ConductivitySpec,
    DomainSpec,
    InitialSpec,
    MaterialSpec,
    MethodSpec,
    OutputSpec,
    SphSpec,
    TimeSpec,
)

__all__ = [
    "Case",
    "DomainSpec",
    "MaterialSpec",
    "ConductivitySpec",
    "ChaosSpec",
    "InitialSpec",
    "BoundarySpec",
    "BoundarySet",
    "TimeSpec",
    "SphSpec",
    "OutputSpec",
    "MethodSpec",
    "load_case",
    "builtin_cases",
    "parse_override",
    "apply_overrides",
    "case_from_dict",
    "EXCLUSIVE_KEYS",
    "SIDES",
    "OUTPUT_FORMATS",
    "METHODS",
]
