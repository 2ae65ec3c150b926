"""declab.mjstruct: the struct offsets the fast loop's callback relies on."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from declab import mjstruct


def test_the_offsets_agree_between_probe_models_and_hold_on_a_third() -> None:
    lay = mjstruct.find_layout()
    assert set(lay.data) == set(mjstruct.DATA_FIELDS)
    assert len(set(lay.data.values())) == len(lay.data)  # distinct fields
    assert all(offset % 8 == 0 for offset in [*lay.data.values(), lay.nuserdata])
    m = mjstruct.probe_model(3, 4)  # neither probe's size
    d = mujoco.MjData(m)
    assert mjstruct.check_trial_structs(m, d, lay) is None
    # userdata found through the struct is the binding's array.
    word = mjstruct.words(d._address, lay.userdata // 8, 1)[0]
    assert int(word) == d.userdata.ctypes.data


def test_a_wrong_offset_is_reported_by_name() -> None:
    lay = mjstruct.find_layout()
    m = mjstruct.probe_model(2, 3)
    d = mujoco.MjData(m)
    moved = mjstruct.StructLayout({**lay.data, "qvel": lay.data["xmat"]}, lay.nuserdata)
    assert "mjData.qvel" in str(mjstruct.check_trial_structs(m, d, moved))
    bad = mjstruct.StructLayout(lay.data, lay.nuserdata + 8)
    assert "nuserdata" in str(mjstruct.check_trial_structs(m, d, bad))


def test_scan_finds_every_occurrence_and_stops_once_all_are_seen() -> None:
    block = np.zeros(3 * mjstruct.SCAN_CHUNK, dtype=np.uint64)
    block[[5, 7, mjstruct.SCAN_CHUNK + 2]] = [11, 11, 13]
    found = mjstruct.scan(block.ctypes.data, {"a": 11, "b": 13})
    assert found == {"a": [40, 56], "b": [8 * (mjstruct.SCAN_CHUNK + 2)]}


def test_an_ambiguous_field_is_an_error() -> None:
    # Two probe sizes that coincide with another size field (nq == nuserdata)
    # make mjModel.nuserdata ambiguous: the search must refuse, not guess.
    m = mjstruct.probe_model(2, 2)
    with pytest.raises(mjstruct.StructLayoutError, match="nuserdata"):
        mjstruct.layout_of(m, mujoco.MjData(m))
