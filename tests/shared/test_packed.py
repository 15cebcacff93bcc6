"""The packed-layout helper (pam_axis.packed.Layout) and the layouts the compiled kernels read."""

from __future__ import annotations

import numpy as np
import pytest

from pam_axis.packed import Layout

ENTRIES = (("a", 1), ("b", 3), ("c", 1), ("d", 2))


def test_offsets_and_size_follow_the_declaration():
    lay = Layout(ENTRIES)
    assert dict(lay.offset) == {"a": 0, "b": 1, "c": 4, "d": 5}
    assert dict(lay.length) == dict(ENTRIES)
    assert lay.size == 7
    assert lay.names == ("a", "b", "c", "d")
    assert tuple(lay) == ENTRIES
    assert lay.slice("b") == slice(1, 4)
    assert lay.slice("d") == slice(5, 7)
    assert "c" in lay and "e" not in lay
    assert isinstance(lay.offset["c"], int)


def test_pack_puts_each_value_at_its_offset_and_unpack_reads_it_back():
    lay = Layout(ENTRIES)
    values = {"d": [6.0, 7.0], "a": 1.5, "c": np.float64(-4.0), "b": np.array([2.0, 3.0, 4.0])}
    vec = lay.pack(values)
    assert vec.dtype == np.float64
    np.testing.assert_array_equal(vec, [1.5, 2.0, 3.0, 4.0, -4.0, 6.0, 7.0])
    back = lay.unpack(vec)
    assert list(back) == ["a", "b", "c", "d"]
    assert back["a"] == 1.5 and type(back["a"]) is float
    assert back["c"] == -4.0
    np.testing.assert_array_equal(back["b"], [2.0, 3.0, 4.0])
    np.testing.assert_array_equal(back["d"], [6.0, 7.0])
    np.testing.assert_array_equal(lay.pack(back), vec)  # round trip
    back["b"][0] = 99.0  # unpack copies: the vector is not a view's base
    assert vec[1] == 2.0


def test_a_length_one_entry_takes_a_one_element_sequence():
    lay = Layout([("x", 1), ("y", 2)])
    np.testing.assert_array_equal(lay.pack({"x": [3.0], "y": (1, 2)}), [3.0, 1.0, 2.0])


def test_duplicate_names_are_refused():
    with pytest.raises(ValueError, match="'b' is declared twice"):
        Layout([("a", 1), ("b", 2), ("b", 1)])


@pytest.mark.parametrize("bad", [0, -1, 1.0, True, "2"])
def test_lengths_must_be_positive_ints(bad):
    with pytest.raises(ValueError, match="must be a positive int"):
        Layout([("a", bad)])


def test_empty_names_and_empty_layouts_are_refused():
    with pytest.raises(ValueError, match="non-empty str"):
        Layout([("", 1)])
    with pytest.raises(ValueError, match="at least one entry"):
        Layout([])


@pytest.mark.parametrize("value", [[1.0, 2.0], [1.0, 2.0, 3.0, 4.0], 1.0, np.ones((3, 1))])
def test_pack_refuses_a_value_of_the_wrong_length(value):
    lay = Layout(ENTRIES)
    values = {"a": 1.0, "b": value, "c": 0.0, "d": [0.0, 0.0]}
    with pytest.raises(ValueError, match="'b' takes 3 value"):
        lay.pack(values)


def test_pack_refuses_missing_and_unknown_entries():
    lay = Layout(ENTRIES)
    with pytest.raises(ValueError, match=r"missing entries \['c'\]"):
        lay.pack({"a": 1.0, "b": [0.0] * 3, "d": [0.0, 0.0]})
    with pytest.raises(ValueError, match=r"unknown entries \['e'\]"):
        lay.pack({"a": 1.0, "b": [0.0] * 3, "c": 0.0, "d": [0.0, 0.0], "e": 1.0})


def test_unpack_refuses_a_vector_of_the_wrong_size():
    lay = Layout(ENTRIES)
    with pytest.raises(ValueError, match=r"shape \(7,\)"):
        lay.unpack(np.zeros(6))
    with pytest.raises(ValueError, match=r"shape \(7,\)"):
        lay.unpack(np.zeros((7, 1)))


def test_a_layout_is_immutable():
    lay = Layout(ENTRIES)
    with pytest.raises(AttributeError):
        lay.size = 3
    with pytest.raises(TypeError):
        lay.offset["a"] = 5
    assert lay == Layout(ENTRIES) and hash(lay) == hash(Layout(ENTRIES))
    assert lay != Layout(ENTRIES[:-1])


def test_the_kernels_offset_constants_are_their_layouts_offsets():
    """The module-level ints the compiled kernels index with come from the declared layouts."""
    from pam_axis.control import mass_estimator, model, nmpc
    from pam_axis.control.rti import kernel
    from pam_axis.twin.actuators import block

    pairs = [
        (model.MC, model.LAYOUT, "carriage_mass"),
        (model.FA, model.LAYOUT, "force_a"),
        (model.VA, model.LAYOUT, "volume_a"),
        (model.LEAK, model.LAYOUT, "leakage"),
        (model.FPS, model.LAYOUT, "pivot_smoothing"),
        (mass_estimator.O_TS, mass_estimator.OPTIONS, "sample_time"),
        (mass_estimator.O_CHANGE_HOLDOFF, mass_estimator.OPTIONS, "change_holdoff"),
        (mass_estimator.D_CHANGES, mass_estimator.DETECTOR, "changes"),
        (nmpc.INFO_FALLBACK, nmpc.INFO, "fallbacks"),
        (nmpc.INFO_COND, nmpc.INFO, "cond"),
        (kernel.INFO_ACTIVE, kernel.INFO, "active"),
        (kernel.INFO_QP_STATUS, kernel.INFO, "qp_status"),
    ]
    for const, lay, name in pairs:
        assert type(const) is int and const == lay.offset[name], name
    assert model.THETA_SIZE == model.LAYOUT.size == model.LAYOUT.offset["pivot_smoothing"] + 1
    assert block.SIZE == block.LAYOUT.size and block.OFFSET["tag"] == 0
    assert mass_estimator.N_OPTIONS == 15 and mass_estimator.N_DETECTOR == 3
    # the RTI names its own statistics: no entries kept only to match the paper NMPC's indices
    assert kernel.INFO.names == ("cost0", "cost1", "eta", "active", "qp_iterations", "qp_status")
    assert nmpc.INFO.size == 7 and kernel.INFO.size == 6


def test_the_control_model_vector_unpacks_into_its_parameters():
    from pam_axis.control.model import LAYOUT, NominalModel

    theta = NominalModel.nominal().theta
    values = LAYOUT.unpack(theta)
    assert values["carriage_mass"] == 18.0
    assert values["force_b"].shape == (5,)
    np.testing.assert_array_equal(LAYOUT.pack(values), theta)
