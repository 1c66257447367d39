"""The person's controls as pure functions: ramps, sticks, record button modes, e-stop, requests."""

import pytest

from rc_testbed.teleop.controls import ControlConfig, ControlState, Inputs, advance, ramp, stick
from rc_testbed.teleop.recorder import CarFrame, EpisodeRecorder

CONFIG = ControlConfig()


def run(inputs: list[Inputs], config: ControlConfig = CONFIG) -> list[ControlState]:
    state, out = ControlState(), []
    for tick in inputs:
        state = advance(state, tick, config)
        out.append(state)
    return out


def held(*keys: str, record: bool = False, pressed: tuple[str, ...] = ()) -> Inputs:
    return Inputs(held=frozenset(keys), pressed=frozenset(pressed), record_held=record)


def test_a_held_key_ramps_to_the_end_stop_and_returns_when_released():
    states = run([held("left")] * 8 + [held()] * 3)
    steering = [round(s.steering, 6) for s in states]
    # 4 /s over 40 ms ticks: 0.16 a tick up to full left lock (+1); released: 8 /s back to centre.
    assert steering == [0.16, 0.32, 0.48, 0.64, 0.8, 0.96, 1.0, 1.0, 0.68, 0.36, 0.04]
    states = run([held("right")] * 2)
    assert [round(s.steering, 6) for s in states] == [-0.16, -0.32]  # right is negative (the car's convention)


def test_throttle_ramps_to_its_cap_forward_and_to_full_brake_back():
    forward = run([held("up")] * 12)
    assert [round(s.throttle, 6) for s in forward][:3] == [0.06, 0.12, 0.18]
    assert forward[-1].throttle == pytest.approx(CONFIG.max_throttle)
    brake = run([held("down")] * 20)
    assert brake[-1].throttle == -1.0


def test_a_gamepad_stick_is_proportional_past_its_dead_zone_and_wins_over_the_keys():
    assert stick(0.05, 0.08) is None and stick(None, 0.08) is None
    assert stick(1.0, 0.08) == pytest.approx(1.0)
    assert stick(-0.54, 0.08) == pytest.approx(-0.5)
    (state,) = run([Inputs(held=frozenset({"left"}), steer_axis=0.54, throttle_axis=1.0)])
    assert state.steering == pytest.approx(-0.5)  # stick right steers right, the held key is overruled
    assert state.throttle == pytest.approx(CONFIG.max_throttle)
    (state,) = run([Inputs(throttle_axis=-1.0)])
    assert state.throttle == pytest.approx(-1.0)


def test_hold_mode_records_while_held_and_toggle_mode_latches_on_presses():
    hold = run([held(), held(record=True, pressed=("record",)), held(record=True), held()])
    assert [s.gate for s in hold] == [False, True, True, False]
    toggle_config = ControlConfig(record_mode="toggle")
    presses = [held(pressed=("record",)), held(), held(), held(pressed=("record",)), held()]
    assert [s.gate for s in run(presses, toggle_config)] == [True, True, True, False, False]


def test_the_emergency_stop_sends_neutral_and_stops_recording_until_pressed_again_or_reset():
    states = run(
        [held("up", record=True)] * 5
        + [held("up", record=True, pressed=("estop",))]
        + [held("up", record=True)] * 2
        + [held("up", record=True, pressed=("reset",))]
    )
    assert states[4].command[1] > 0 and states[4].gate
    for s in states[5:8]:
        assert s.estopped and s.command == (0.0, 0.0) and not s.gate
    assert not states[8].estopped and states[8].reset and states[8].throttle == 0.0  # a reset starts from neutral


def test_pause_and_one_tick_requests():
    states = run([held(pressed=("pause",)), held(record=True), held(pressed=("pause", "erase", "quit"))])
    assert states[0].paused and not states[1].gate  # nothing is recorded while paused
    assert not states[2].paused and states[2].erase and states[2].quit
    assert not run([held(), held()])[1].erase


def test_bad_inputs_and_settings_are_refused():
    with pytest.raises(ValueError, match="unknown keys or buttons"):
        Inputs(pressed=frozenset({"honk"}))
    with pytest.raises(ValueError, match="record_mode"):
        ControlConfig(record_mode="always")
    assert ramp(0.0, 1.0, 4.0, 0.04) == pytest.approx(0.16)


def _frame(gate: bool, mode: str = "recovery") -> CarFrame:
    import numpy as np

    return CarFrame(np.zeros((4, 4, 3), np.uint8), (0.1, 0.2), (0.1, 0.2), gate, mode, 1.0, (0, 0, 0), (0, 0, 0))


def test_the_recorder_keeps_every_frame_erases_only_gates_and_numbers_segments():
    import numpy as np

    rec = EpisodeRecorder(1)
    for t in range(6):
        rec.add([_frame(gate=t >= 2)], t * 0.04, np.zeros(3), np.zeros(2))
    rec.new_segment()
    rec.new_segment()  # twice in a row: still one new segment
    rec.add([_frame(gate=True)], 0.0, np.zeros(3), np.zeros(2))  # time starts again in the new segment
    assert rec.erase(0, 3) == 3  # frames 4, 5 and the new segment's one
    cars, state = rec.columns()
    assert cars[0]["gate"].tolist() == [False, False, True, True, False, False, False]
    assert cars[0]["segment"].tolist() == [0] * 6 + [1]
    assert cars[0]["mode"].tolist()[-1] == 0  # an erased correction is plain lap driving
    assert state["time_s"].shape == (7,)
    with pytest.raises(ValueError, match="within a segment"):
        rec.add([_frame(gate=False)], 0.0, np.zeros(3), np.zeros(2))
