"""Reference trajectories: the `Reference` type, its `.npz` format, and the registry.

>>> from mimic_envs import references
>>> ref = references.load("go2w", "FrontFlip")
>>> frame = ref.sample(0.5)          # interpolated state at mid-phase
>>> [e.skill for e in references.list_references("go2")]
['Bound', 'Trot']
"""

from mimic_envs.references.reference import (
    MIN_DURATION_S,
    InvalidReferenceError,
    Reference,
    ReferenceFrame,
)
from mimic_envs.references.registry import (
    BUILTIN_DIR,
    BuiltinReferenceError,
    ReferenceExistsError,
    ReferenceInfo,
    ReferenceNotFoundError,
    SkillNameCaseError,
    case_twin,
    env_id,
    find,
    list_references,
    load,
    load_file,
    mimic_home,
    refuse_case_twin,
    remove,
    save,
    user_reference_dir,
    write_npz_atomic,
)
from mimic_envs.references.skill_names import SKILL_NAME

__all__ = [
    "BUILTIN_DIR",
    "MIN_DURATION_S",
    "SKILL_NAME",
    "BuiltinReferenceError",
    "InvalidReferenceError",
    "Reference",
    "ReferenceExistsError",
    "ReferenceFrame",
    "ReferenceInfo",
    "ReferenceNotFoundError",
    "SkillNameCaseError",
    "case_twin",
    "env_id",
    "find",
    "list_references",
    "load",
    "load_file",
    "mimic_home",
    "refuse_case_twin",
    "remove",
    "save",
    "user_reference_dir",
    "write_npz_atomic",
]
