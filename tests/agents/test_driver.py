"""A saved individual acting alone: one car, a batch, plain torch export."""

from __future__ import annotations

import numpy as np
import pytest

from agents import Driver, make_controller


def _driver(kind: str = "sensor") -> Driver:
    c = make_controller(kind)
    rng = np.random.default_rng(0)
    g = c.clip(rng.normal(scale=2.0, size=(1, c.genome_size)))[0]
    return Driver(c, g, {"seed": 0})


def test_act_batch_equals_the_population_call(make_obs) -> None:
    d = _driver()
    obs = make_obs(20)
    expected = d.controller.act(d.genome[None], np.zeros(20, dtype=int), obs)
    np.testing.assert_array_equal(d.act_batch(obs), expected)


def test_act_takes_one_car_as_batch_scalars_or_mapping(make_obs) -> None:
    d = _driver()
    obs = make_obs(6, seed=3)
    batch = d.act_batch(obs)
    for i in range(6):
        one = {f: getattr(obs, f)[i] for f in obs.__dataclass_fields__}
        with_axis = {f: getattr(obs, f)[i : i + 1] for f in obs.__dataclass_fields__}
        action = d.act(one)
        assert isinstance(action, int)
        assert action == batch[i] == d.act(with_axis)
    with pytest.raises(ValueError, match="not one car"):
        d.act(obs)
    with pytest.raises(TypeError, match="not a flat vector"):
        d.act(np.zeros(6))
    one = {f: getattr(obs, f)[0] for f in obs.__dataclass_fields__}
    for field, value in (("speed", np.nan), ("wall", [0.0, np.inf, 0.0])):
        with pytest.raises(ValueError, match=f"^observation: {field} holds a NaN or infinite"):
            d.act({**one, field: value})
    for field, value, reason in (("aim", "0.1", "<U3 values, not numbers"),
                                 ("speed", True, "bool values, not numbers")):
        with pytest.raises(ValueError, match=f"^observation field '{field}' holds {reason}$"):
            d.act({**one, field: value})


def test_act_batch_checks_the_fields_it_reads(make_obs) -> None:
    import dataclasses

    d = _driver()
    obs = make_obs(5, seed=2)
    wall = np.array(obs.wall, dtype=np.float64)
    wall[3, 1] = np.nan
    with pytest.raises(ValueError, match=r"^observation: wall holds a NaN or infinite"):
        d.act_batch(dataclasses.replace(obs, wall=wall))
    fields = {f: getattr(obs, f) for f in obs.__dataclass_fields__}
    with pytest.raises(ValueError, match=r"^observation field 'speed' holds <U1 values"):
        d.act_batch({**fields, "speed": np.array(["a"] * 5)})
    np.testing.assert_array_equal(d.act_batch(fields), d.act_batch(obs))
    # a field the driver does not read is not looked at
    newtonian = np.full_like(np.asarray(obs.newtonian, dtype=np.float64), np.inf)
    np.testing.assert_array_equal(
        d.act_batch(dataclasses.replace(obs, newtonian=newtonian)), d.act_batch(obs))


def test_sensor_spec_and_meta() -> None:
    d = _driver()
    assert d.kind == "sensor"
    assert d.sensor_angles.shape == d.sensor_reaches.shape == (3,)
    assert np.all(np.abs(d.sensor_angles) <= np.pi / 2)
    assert d.meta == {"seed": 0}
    assert _driver("newtonian").sensor_angles.shape == (0,)


def test_wrong_genome_length_is_refused() -> None:
    c = make_controller("open-loop")
    with pytest.raises(ValueError, match="expected 20"):
        Driver(c, np.zeros(19))


@pytest.mark.parametrize("kind", ["action-sequence", "force-field"])
def test_non_neural_kinds_have_no_torch_module(kind: str) -> None:
    with pytest.raises(TypeError, match="not neural"):
        _driver(kind).to_torch()


def test_an_observation_without_a_field_the_driver_reads_names_it() -> None:
    c = make_controller("sensor")
    d = Driver(c, np.zeros(c.genome_size))
    with pytest.raises(ValueError, match=r"observation: the field 'aim' is missing \(an "
                                         r"observation has speed, wall, aim, "):
        d.act({"speed": 1.0, "wall": [0.0, 0.0, 0.0]})
    with pytest.raises(ValueError, match="the field 'wall' is missing"):
        d.act(type("Obs", (), {"speed": 1.0})())
    sequence = _driver("action-sequence")  # reads step, and speed to count the cars
    assert sequence.act({"step": 3, "speed": 0.0}) == int(sequence.genome[3])
    with pytest.raises(ValueError, match=r"the field 'speed' is missing .*a driver reads speed, "
                                         r"which counts the cars"):
        sequence.act({"step": 3})
    for step in (-1, 2.5):  # the sequence would read a position that no step has
        with pytest.raises(ValueError, match=rf"^observation field 'step' holds \[{step}\]: "
                                             r"steps are whole numbers from 0$"):
            sequence.act({"step": step, "speed": 0.0})
    assert sequence.act({"step": 7.0, "speed": 0.0}) == int(sequence.genome[7])


def test_a_driver_says_what_it_is() -> None:
    sensor = make_controller("sensor")
    genome = sensor.initial_population(1, np.random.default_rng(0))[0]
    assert repr(Driver(sensor, genome, meta={"track": "classic", "fitness": 3.2})) == (
        f"Driver(sensor, {sensor.genome_size} genes, 3 wall sensors, meta: track, fitness)")
    open_loop = make_controller("open-loop")
    assert repr(Driver(open_loop, np.zeros(open_loop.genome_size))) == (
        f"Driver(open-loop, {open_loop.genome_size} genes)")
