"""The safe index-string evaluator (toolbox segmentstr/readoneline index expressions)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from navbook.io import IndexString, IndexStringError
from navbook.io.indexstr import _IndexFit


def positions(text: str, ntok: int, labelled: bool = True, sdown: int = 1):
    """Data positions as 1-based token numbers (the plan gives numeric-token offsets)."""
    ix = IndexString(text, labelled)
    plan = ix.plan(ntok, sdown)
    shift = 2 if labelled else 1
    out = []
    for p in plan.data:
        out.append((p + shift).tolist() if isinstance(p, np.ndarray) else p + shift)
    return plan, out


def test_manual_examples():
    # readoneline's example '2,3,4:3:end,5:3:end,6:3:end' on 'label t n phi rho sigma ...'
    plan, pos = positions("2,3,4:3:end,5:3:end,6:3:end", ntok=3 + 3 * 4)
    assert not plan.label
    assert plan.time == 0
    assert pos == [3, [4, 7, 10, 13], [5, 8, 11, 14], [6, 9, 12, 15]]
    # '1,2,end:-1:3' keeps x, y, sxx, syy, sxy together in reverse
    plan, pos = positions("1,2,end:-1:3", ntok=7)
    assert plan.label and pos == [[7, 6, 5, 4, 3]]


def test_label_time_mapping_by_text():
    ix = IndexString("1,2,3", True)
    assert [e.kind for e in ix.elements] == ["label", "time", "data"]
    ix = IndexString("2,4,3", True)  # the label ignored, data swapped
    assert [e.kind for e in ix.elements] == ["time", "data", "data"]
    assert not ix.has_label
    ix = IndexString("1,2,3", False)  # unlabelled: '1' is the timestamp, '2' data
    assert [e.kind for e in ix.elements] == ["time", "data", "data"]
    plan = ix.plan(3)
    assert plan.time == 0 and plan.data == (1, 2)
    # blanks around elements are ignored
    assert [e.kind for e in IndexString(" 1 , 2 ,3 ", True).elements] == ["label", "time", "data"]


def test_floor_ceil_round_fix_and_arithmetic():
    _, pos = positions("1,2,4:2:floor(end/2),5:2:end", ntok=23)
    assert pos == [[4, 6, 8, 10], list(range(5, 24, 2))]
    _, pos = positions("2,ceil(end/2)", ntok=7)
    assert pos == [4]
    _, pos = positions("2,round(end/2)", ntok=7)  # 3.5 rounds away from zero
    assert pos == [4]
    _, pos = positions("2,round(5/2)", ntok=7)
    assert pos == [3]  # MATLAB round(2.5) = 3 (not banker's 2)
    _, pos = positions("2,fix(end/2)", ntok=7)
    assert pos == [3]
    _, pos = positions("2,(end-1)*1-2+-1", ntok=9)
    assert pos == [5]
    _, pos = positions("2,-(-3)", ntok=4)
    assert pos == [3]


def test_negative_steps_and_empty_ranges():
    _, pos = positions("1,2,3,end-1:-2:4,end:-2:5", ntok=9)
    assert pos == [3, [8, 6, 4], [9, 7, 5]]
    # an empty range gives an empty field (beacon line 'B t 0')
    _, pos = positions("1,2,3,4:2:end,5:2:end", ntok=3)
    assert pos == [3, [], []]


def test_spatial_downsampling_keeps_first_of_every_mth():
    _, pos = positions("1,2,3,4:2:end", ntok=3 + 20, sdown=3)
    assert pos == [3, [4, 10, 16, 22]]


def test_scalar_vs_range_fields():
    ix = IndexString("1,2,3,4:4,5:2:end", True)
    assert ix.scalar_fields == (True, False, False)
    assert ix.n_data == 3


@pytest.mark.parametrize(
    "text, needle",
    [
        ("1,3,4", "no timestamp"),
        ("", "empty"),
        ("1,,2", "empty element"),
        ("1,2,system(3)", "unknown name 'system'"),
        ("1,2,__import__('os')", "unknown name"),
        ("1,2,3;4", "unexpected character ';'"),
        ("1,2,3:", "unexpected end"),
        ("1,2,(3", "unexpected end of expression"),
        ("1,2,(3))", "unexpected ')'"),
        ("1,2,1:2:3:4", "at most two colons"),
        ("1,2,0", "not a positive integer"),
        ("1,2,-1", "not a positive integer"),
        ("1,2,1.5", "not a positive integer"),
        ("1,2,3/0", "division by zero"),
        ("1,2,2,2", "maps the time twice"),
        # review A1: non-finite numbers were an OverflowError/ValueError from math.floor
        ("1,2,3,1e400", "not finite"),
        ("1,2,3,-1e400", "not finite"),
        ("1,2,floor(1e400)", "not finite"),
        ("1,2,round(1e400)", "not finite"),
        ("1,2,1e400-1e400", "not finite"),
        ("1,2,4:1e400", "not finite"),
        ("1,2,end-1e400:end", "not finite"),
        ("1,2,1e300*1e300", "overflows"),
        ("1,2,1e300*1e300-1e300*1e300", "overflows"),
        ("1,2,-1e300:1e-300:1e300", "too long"),
        ("1,2,1:1e-300:2", "too long"),
        # review A2: deep nesting was a RecursionError
        ("1,2," + "(" * 3000 + "3" + ")" * 3000, "nested too deeply"),
        ("1,2," + "-" * 3000 + "3", "nested too deeply"),
        ("1,2," + "floor(" * 3000 + "3" + ")" * 3000, "nested too deeply"),
        ("1,2," + "(" * 101 + "3" + ")" * 101, "nested too deeply"),
    ],
)
def test_bad_index_strings(text, needle):
    with pytest.raises(IndexStringError) as e:
        IndexString(text, True, source="s.m", line=7, field="params.sensor1.indexstr")
    msg = str(e.value)
    assert needle in msg
    assert msg.startswith("setup file s.m, line 7, field params.sensor1.indexstr:")
    assert len(msg) < 400  # a 6000-character element is shown shortened


def test_nesting_up_to_the_limit_and_long_flat_chains_work():
    from navbook.io.indexstr import MAX_DEPTH

    _, pos = positions("1,2," + "(" * MAX_DEPTH + "3" + ")" * MAX_DEPTH, ntok=4)
    assert pos == [3]
    _, pos = positions("1,2," + "-" * MAX_DEPTH + "3", ntok=4)  # an even number of signs
    assert pos == [3]
    _, pos = positions("1,2," + "floor(" * MAX_DEPTH + "end" + ")" * MAX_DEPTH, ntok=5)
    assert pos == [5]
    # a chain a + b + ... is flat: its length is no nesting (3000 terms, then - 2997)
    _, pos = positions("1,2," + "+".join(["1"] * 3000) + "-2997", ntok=4)
    assert pos == [3]
    _, pos = positions("1,2,end" + "*1" * 3000 + "/1" * 3000, ntok=6)
    assert pos == [6]


def test_overflow_that_depends_on_the_line_is_caught_when_planned():
    ix = IndexString("1,2,end*1e300*1e300", True)  # fine until a line gives end a value
    with pytest.raises(_IndexFit, match="overflows"):
        ix.plan(4)
    ix = IndexString("1,2,3:1e-300:end", True)
    with pytest.raises(_IndexFit, match="too long"):
        ix.plan(4)


def test_index_beyond_the_line_is_caught_per_line():
    ix = IndexString("1,2,4,3", True)  # fine for 4 tokens
    ix.plan(4)
    with pytest.raises(_IndexFit, match="beyond the end of the line"):
        ix.plan(3)
    with pytest.raises(_IndexFit, match="no timestamp"):
        IndexString("1,2,3", True).plan(1)
    with pytest.raises(_IndexFit, match="label"):
        IndexString("2,end-2:end", True).plan(3)  # would take the label token as data


@given(
    a=st.integers(1, 40),
    s=st.integers(-7, 7).filter(lambda v: v != 0),
    b=st.integers(1, 40),
)
def test_colon_matches_matlab_semantics(a, s, b):
    # unlabelled lines: token 1 is the timestamp and may also be used as data
    _, pos = positions(f"1,{a}:{s}:{b}", ntok=45, labelled=False)
    assert pos == [list(range(a, b + (1 if s > 0 else -1), s))]


@given(ntok=st.integers(4, 60), a=st.integers(0, 2))
def test_end_arithmetic(ntok, a):
    _, pos = positions(f"1,2,end-{a},floor((end+1)/2)", ntok)
    assert pos == [ntok - a, (ntok + 1) // 2]
