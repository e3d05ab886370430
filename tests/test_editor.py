"""The live editor's rules (groundstation/editor.py, issue 17's first part): for each rule a
legal cut passes, and each way of breaking it is refused with the rule's name."""

from __future__ import annotations

import math

import pytest

from groundstation.config import ConfigError
from groundstation.editor import (EditorConfig, ShotView, editor_config_from_table, jump_rule, length_rule,
                                  line_rule, may_cut, overdue, settled_rule)
from groundstation.types import ShotSize

CFG = EditorConfig()
ACTORS = {"A": (-1.0, 0.0, 1.6), "B": (1.0, 0.0, 1.6)}


def view(drone, camera, subjects=("A", "B"), size=ShotSize.MS, in_frame=True, err=0.01):
    return ShotView(drone, f"{size.value} on {' and '.join(subjects)}", size, tuple(subjects), camera, ACTORS,
                    in_frame, err)


def around(subject, bearing_deg, r=2.0):
    x, y, z = ACTORS[subject]
    return (x + r * math.cos(math.radians(bearing_deg)), y + r * math.sin(math.radians(bearing_deg)), 1.6)


# -- the 180 degree line


def test_line_same_side_passes_and_crossing_is_refused():
    south_a, south_b = (-1.8, -1.5, 1.6), (1.8, -1.5, 1.6)  # shot / reverse shot, both south of A-B
    assert line_rule(view("D1", south_a), view("D2", south_b), CFG).ok
    north = (1.8, 1.5, 1.6)
    d = line_rule(view("D1", south_a), view("D2", north), CFG)
    assert not d.ok and d.rule == "line" and "180 degree" in d.reason and "line rule" in str(d)
    # singles of A and of B count too: the line is between the two actors of the two shots
    d = line_rule(view("D1", south_a, ("A",)), view("D2", north, ("B",)), CFG)
    assert not d.ok and d.rule == "line"


def test_a_neutral_shot_on_the_line_may_be_crossed_through():
    on_line = (3.0, 0.2, 1.6)  # beyond B, on the line (4 deg off it, seen from the midpoint)
    assert line_rule(view("D1", (-1.8, -1.5, 1.6)), view("D2", on_line), CFG).ok
    assert line_rule(view("D2", on_line), view("D3", (1.8, 1.5, 1.6)), CFG).ok
    # with a 1 deg neutral zone the same camera (north of the line by 4 deg) is across it
    strict = EditorConfig(neutral_deg=1.0)
    d = line_rule(view("D1", (-1.8, -1.5, 1.6)), view("D2", on_line), strict)
    assert not d.ok and d.rule == "line"


# -- the 30 degree and size rules


def test_jump_rule_angle_or_size():
    a0 = view("D1", around("A", -90), ("A",))
    assert jump_rule(a0, view("D2", around("A", -50), ("A",)), CFG).ok  # 40 deg round A
    assert jump_rule(a0, view("D2", around("A", -80), ("A",), ShotSize.CU), CFG).ok  # MS -> CU: 2 sizes
    d = jump_rule(a0, view("D2", around("A", -80), ("A",)), CFG)  # 10 deg, same size
    assert not d.ok and d.rule == "jump" and "jump cut" in d.reason and "10 deg" in d.reason
    d = jump_rule(a0, view("D2", around("A", -75), ("A",), ShotSize.MCU), CFG)  # 15 deg, one size
    assert not d.ok and d.rule == "jump" and "1 size step" in d.reason
    # another main subject: no jump
    assert jump_rule(a0, view("D2", around("B", -85), ("B",)), CFG).ok
    # the angle wraps round +-180
    assert not jump_rule(view("D1", around("A", 175), ("A",)), view("D2", around("A", -175), ("A",)), CFG).ok


# -- length and settled


def test_length_and_overdue():
    assert length_rule(2.5, CFG).ok
    d = length_rule(1.2, CFG)
    assert not d.ok and d.rule == "length" and "1.2 s" in d.reason
    assert not overdue(11.9, CFG) and overdue(12.0, CFG)


def test_settled_rule():
    assert settled_rule(view("D2", (0, -2, 1.6)), CFG).ok
    d = settled_rule(view("D2", (0, -2, 1.6), in_frame=False), CFG)
    assert not d.ok and d.rule == "settled" and "in frame" in d.reason
    d = settled_rule(view("D2", (0, -2, 1.6), err=0.2), CFG)
    assert not d.ok and d.rule == "settled" and "0.200" in d.reason
    assert not settled_rule(view("D2", (0, -2, 1.6), err=None), CFG).ok


# -- the decision


def test_may_cut_names_the_first_rule_that_refuses():
    on_air = view("D1", (-1.8, -1.5, 1.6))
    good = view("D2", (1.8, -1.5, 1.6))
    assert may_cut(on_air, 3.0, good, CFG).ok
    assert may_cut(None, 0.0, good, CFG).ok  # nothing on air: only settled counts
    assert may_cut(on_air, 1.0, good, CFG).rule == "length"
    assert may_cut(on_air, 3.0, view("D2", (1.8, 1.5, 1.6)), CFG).rule == "line"
    assert may_cut(on_air, 3.0, view("D2", (1.8, -1.5, 1.6), err=0.3), CFG).rule == "settled"
    assert may_cut(on_air, 3.0, view("D1", (1.8, -1.5, 1.6)), CFG).rule == "same"


def test_editor_config_errors_name_the_key():
    assert editor_config_from_table({}) == CFG
    assert editor_config_from_table({"min_shot_s": 1, "min_size_steps": 3}).min_size_steps == 3
    with pytest.raises(ConfigError, match=r"editor: unknown key 'min_shot'"):
        editor_config_from_table({"min_shot": 1})
    with pytest.raises(ConfigError, match=r"editor.min_size_steps: must be a positive integer"):
        editor_config_from_table({"min_size_steps": 1.5})
    with pytest.raises(ConfigError, match=r"editor: max_shot_s 2 must be above min_shot_s 3"):
        editor_config_from_table({"min_shot_s": 3, "max_shot_s": 2})
    with pytest.raises(ConfigError, match=r"editor.settled_error: must be positive"):
        editor_config_from_table({"settled_error": 0})
