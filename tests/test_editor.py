"""The live editor's rules (groundstation/editor.py, issue 17's first part): for each rule a
legal cut passes, and each way of breaking it is refused with the rule's name."""

from __future__ import annotations

import math

import pytest

from groundstation.config import ConfigError
from groundstation.editor import (EditorConfig, Programme, ShotView, auto_cut, cut_legal, editor_config_from_table,
                                  jump_rule, length_rule, line_rule, load_editor_config, may_cut, overdue,
                                  settled_rule)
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
    # on its way: the error is against the transition's present composition, not settled
    moving = ShotView("D2", "MS on A", ShotSize.MS, ("A",), (0, -2, 1.6), ACTORS, True, 0.001, 0.4)
    d = settled_rule(moving, CFG)
    assert not d.ok and d.rule == "settled" and "on its way" in d.reason and "40%" in d.reason
    assert settled_rule(ShotView("D2", "MS on A", ShotSize.MS, ("A",), (0, -2, 1.6), ACTORS, True, 0.001, 1.0),
                        CFG).ok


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
    with pytest.raises(ConfigError, match=r"editor: auto_shot_s 9 must be within"):
        editor_config_from_table({"auto_shot_s": 9, "max_shot_s": 8})
    assert load_editor_config() == CFG  # config/editor.toml holds the defaults


# -- the programme and the automatic editor


def test_programme_records_cuts_and_lengths():
    p = Programme()
    assert p.on_air is None and p.on_air_for(5.0) == 0.0 and p.last_on_air("D1") == -math.inf
    p = p.cut(3.0, "D1", "MS on A", "the director").cut(9.5, "D2", "MS on B", "auto")
    assert p.on_air == "D2" and p.on_air_for(12.0) == 2.5 and p.last_on_air("D1") == 3.0
    assert [(c.t, c.drone, c.reason) for c in p.cuts] == [(3.0, "D1", "the director"), (9.5, "D2", "auto")]


def test_auto_cut_waits_for_its_rhythm_then_takes_the_legal_shot_off_air_longest():
    south_a, south_b, north = (-1.8, -1.5, 1.6), (1.8, -1.5, 1.6), (0.0, 2.5, 1.6)
    views = {"D1": view("D1", south_a), "D2": view("D2", south_b), "D3": view("D3", north)}
    p = Programme(auto=True)
    first = auto_cut(p, 0.0, views, CFG)
    assert first is not None and first[0] == "D1" and "first settled" in first[1]
    p = p.cut(0.0, "D1", "", first[1])
    assert auto_cut(p, CFG.auto_shot_s - 0.1, views, CFG) is None  # not yet
    d, why = auto_cut(p, CFG.auto_shot_s, views, CFG)
    assert d == "D2" and "ran 6.0 s" in why  # D3 is across the line from D1: never chosen
    p = p.cut(6.0, "D2", "", why)
    assert auto_cut(p, 12.0, views, CFG)[0] == "D1"  # D1 was off air longest (D3 never legal)
    # no legal, settled shot: the shot on air runs on
    unsettled = {"D1": views["D1"], "D2": view("D2", south_b, err=0.3), "D3": views["D3"]}
    assert auto_cut(Programme("D1", 0.0, True), 20.0, unsettled, CFG) is None


def test_auto_cut_leaves_a_shot_that_lost_its_subjects_at_once():
    south_a, south_b = (-1.8, -1.5, 1.6), (1.8, -1.5, 1.6)
    p = Programme("D1", 10.0, True)
    lost = {"D1": view("D1", south_a, in_frame=False), "D2": view("D2", south_b)}
    d, why = auto_cut(p, 10.5, lost, CFG)  # half a second on air: the length rule gives way
    assert d == "D2" and "lost its subjects" in why
    d, why = auto_cut(p, 10.5, {"D2": view("D2", (1.8, 1.5, 1.6))}, CFG)  # D1 gone; D2 across: still cut
    assert d == "D2" and "no longer shoots" in why


def test_cut_legal_is_the_line_and_jump_rules_only():
    on_air = view("D1", (-1.8, -1.5, 1.6))
    assert cut_legal(on_air, view("D2", (1.8, -1.5, 1.6), in_frame=False, err=None), CFG).ok
    assert cut_legal(on_air, view("D2", (1.8, 1.5, 1.6)), CFG).rule == "line"
