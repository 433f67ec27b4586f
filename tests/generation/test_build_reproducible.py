"""The built-in library compiles to the same files on any numpy / MuJoCo build: ties between
symmetric joints or legs name the first of them, and the freshness check reads the unit-test
figures to a tolerance."""

import json

import numpy as np
import pytest

from mimic_envs import references
from reference_gen.library import build
from reference_gen.validation.peaks import first_peak


def test_first_peak_breaks_rounding_ties_towards_the_first():
    assert first_peak([0.5, 2.0, 2.0 + 1e-15, 1.0]) == 1  # np.argmax says 2
    assert first_peak([1e-18, 3e-18, 2e-19]) == 0  # all zero up to rounding
    assert first_peak([1.0, 2.0, 3.0]) == 2
    assert first_peak([-np.inf, -1.0]) == 1


@pytest.mark.parametrize("bad", [[], [[1.0, 2.0]]])
def test_first_peak_refuses_what_has_no_single_peak(bad):
    with pytest.raises(ValueError, match="1-D"):
        first_peak(bad)


def test_symmetric_thighs_name_the_first_joint():
    """The built-in FrontFlip loads its left and right thighs alike: the figures name the
    first one, RL before RR, whichever is larger in the last bits."""
    details = references.load("go2w", "FrontFlip").meta["unit_tests"]["figures"]
    assert details["dynamic_plausibility"]["details"]["peak_torque_joint"] == "RL_thigh_joint"


def _shipped_with(path, tmp_path, edit):
    with np.load(path) as f:
        data = dict(f)
    meta = json.loads(str(data["meta"]))
    edit(meta)
    data["meta"] = np.array(json.dumps(meta))
    out = tmp_path / path.name
    np.savez(out, **data)
    return out


def test_freshness_check_reads_figures_to_a_tolerance(tmp_path):
    record = next(r for r in build.LIBRARY if (r.robot, r.skill) == ("go2", "Trot"))
    ref = build.build_reference(record).reference
    path = references.find("go2", "Trot", source="builtin")

    def nudge(meta):
        d = meta["unit_tests"]["figures"]["dynamic_plausibility"]["details"]
        d["mean_residual"] *= 1 + 1e-13

    def change(meta):
        meta["unit_tests"]["figures"]["dynamic_plausibility"]["details"]["mean_residual"] += 0.01

    def rename(meta):
        meta["prompt"] = meta["prompt"] + " "

    assert build.reference_differences(ref, _shipped_with(path, tmp_path, nudge), atol=1e-9) == []
    assert build.reference_differences(ref, _shipped_with(path, tmp_path, nudge)) == ["meta"]
    for edit in (change, rename):
        assert build.reference_differences(ref, _shipped_with(path, tmp_path, edit), atol=1e-9) == [
            "meta"
        ]
