"""The CiA 402 definitions the EPOS4 driver and the emulator share (exo_core.canopen)."""

from __future__ import annotations

import pytest

from exo_core.canopen import cia402
from exo_core.canopen.cia402 import State


@pytest.mark.parametrize(("state", "word"), sorted(cia402.STATUSWORD_OF.items(), key=str))
def test_each_state_reads_back_from_its_statusword(state: State, word: int) -> None:
    assert cia402.state_of(word) is state
    # Bits outside the patterns (remote, target reached, warning, manufacturer) change nothing.
    assert cia402.state_of(word | 0x0200 | 0x0400 | 0x0080 | 0x4000) is state


def test_fault_bit_and_unknown_patterns() -> None:
    assert cia402.state_of(0x0008) is State.FAULT
    assert cia402.state_of(0x000F) is State.FAULT_REACTION_ACTIVE
    assert cia402.state_of(0x0001) is None  # no CiA 402 pattern
    assert cia402.STATUSWORD_OF[State.FAULT] & cia402.STATUSWORD_FAULT_BIT


def test_emcy_meanings_name_the_code() -> None:
    assert cia402.emcy_meaning(0x8130) == "0x8130 life guard or heartbeat error"
    assert cia402.emcy_meaning(0x2399) == "0x2399 current (code not listed)"
    assert cia402.emcy_meaning(0xFF42) == "0xFF42 device specific (code not listed)"
    assert "unknown" in cia402.emcy_meaning(0xA001)


def test_frame_bits_and_the_default_budget() -> None:
    """Davis et al. 2007, Eq. 1 with g = 34: 55 bits for SYNC, 135 for 8 data bytes."""
    assert cia402.frame_bits(0) == 55
    assert cia402.frame_bits(8) == 135
    with pytest.raises(ValueError):
        cia402.frame_bits(9)
    default = cia402.bus_budget(3, 1000.0)
    assert default.bits_per_cycle == 55 + 3 * (95 + 135) and default.fits()
    assert default.load == pytest.approx(0.745)
    with_velocity = cia402.bus_budget(3, 1000.0, tpdo_bytes=(8, 4))
    assert with_velocity.load > 1.0 and not with_velocity.fits()
    assert cia402.bus_budget(3, 500.0, tpdo_bytes=(8, 4)).fits()


def test_pdo_layouts_fit_a_frame() -> None:
    for layout in (cia402.RPDO1, cia402.TPDO1):
        assert sum(bits for _obj, bits in layout) <= 64
