"""Kind names and options as the command line gives them."""

from __future__ import annotations

import numpy as np
import pytest

from agents import (
    ActionSequenceParams,
    ForceFieldParams,
    NewtonianParams,
    OpenLoopParams,
    SensorDriver,
    SensorDriverParams,
    cli_controller,
    make_controller,
    names,
)


def test_names_are_the_command_line_kinds() -> None:
    assert names() == ["action-sequence", "force-field", "newtonian", "open-loop", "sensor"]
    for kind in names():
        c = make_controller(kind)
        assert c.kind == kind
        assert type(c)(c.params).options() == c.options()


def test_lesion_flags_map_to_sensor_options() -> None:
    c = cli_controller("sensor", no_wall_sensors=True)
    assert isinstance(c, SensorDriver) and not c.params.wall_sensors and c.params.aim_sensor
    c = cli_controller("sensor", no_aim_sensor=True)
    assert isinstance(c, SensorDriver) and c.params.wall_sensors and not c.params.aim_sensor
    with pytest.raises(ValueError, match="apply to 'sensor'"):
        cli_controller("newtonian", no_aim_sensor=True)


def test_force_field_takes_the_track_size() -> None:
    c = make_controller("force-field", width=600, height=400)
    assert c.genome_size == 2 * 30 * 20
    assert isinstance(c.options()["width"], float)


@pytest.mark.parametrize(
    ("kind", "options", "message"),
    [
        ("rocket", {}, "unknown controller kind 'rocket'"),
        ("sensor", {"hiden": 4}, "unknown option 'hiden'"),
        ("sensor", {"hidden": 4.5}, "option hidden must be int"),
        ("sensor", {"wall_sensors": 1}, "option wall_sensors must be bool"),
        ("sensor", {"hidden": 0}, r"sensor: hidden must lie in 1\.\.1000, got 0"),
        ("sensor", {"n_opponents": -3}, r"n_opponents must lie in 0\.\.32, got -3"),
        ("sensor", {"n_wall_sensors": -1}, r"n_wall_sensors must lie in 0\.\.100"),
        # Bounded above too: a file cannot ask for a genome that does not fit in memory.
        ("sensor", {"hidden": 10**8}, r"hidden must lie in 1\.\.1000, got 100000000"),
        ("sensor", {"n_wall_sensors": 10**8}, r"n_wall_sensors must lie in 0\.\.100"),
        ("sensor", {"n_opponents": 10**8}, r"n_opponents must lie in 0\.\.32"),
        ("sensor", {"sigma": 1e308}, r"sensor: sigma must lie in 0\.\.1000, got 1e\+308"),
        ("sensor", {"sigma": float("nan")}, "sigma must lie in 0..1000, got nan"),
        ("newtonian", {"hidden": 1001}, r"newtonian: hidden must lie in 1\.\.1000"),
        ("newtonian", {"sigma": -0.1}, r"newtonian: sigma must lie in 0\.\.1000"),
        ("open-loop", {"horizon": 10**7}, r"open-loop: horizon must lie in 1\.\.1000000"),
        ("open-loop", {"hidden": 0}, r"open-loop: hidden must lie in 1\.\.1000"),
        ("action-sequence", {"length": 10**7}, r"action-sequence: length must lie in 1\.\.1000000"),
        ("force-field", {"sigma": float("inf")}, r"force-field: sigma must lie in 0\.\.1000"),
        ("sensor", {"max_reach": float("inf")}, "max_reach must be a finite number > 0"),
        ("open-loop", {"sigma": "0.1"}, "option sigma must be float"),
        ("sensor", {"max_reach": 10**400}, "option max_reach is beyond float64's range"),
        ("force-field", {"width": 1e308, "cell": 1e-10}, "at most 1,000,000 cells, got inf x "),
        ("force-field", {"width": 2000, "height": 2000, "cell": 1}, "cells, got 2,000 x 2,000"),
        ("sensor", {"hidden": True}, "option hidden must be int, got True"),
        ("sensor", {"hidden": 10**5000}, "hidden must lie in 1..1000, got a very large integer$"),
        ("sensor", {"hidden": "5" * 100}, r"must be int, got '5{36}\.\.\.$"),  # 40 characters
    ],
)
def test_bad_options_are_one_line_errors(kind: str, options: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message) as err:
        make_controller(kind, **options)
    assert "\n" not in str(err.value)


@pytest.mark.parametrize(
    ("params", "field"),
    [(SensorDriverParams, "hidden"), (SensorDriverParams, "n_wall_sensors"),
     (NewtonianParams, "hidden"), (OpenLoopParams, "horizon"), (ActionSequenceParams, "length")],
)
def test_parameter_dataclasses_check_types_as_make_controller_does(params: type,
                                                                   field: str) -> None:
    with pytest.raises(ValueError, match=f"option {field} must be int, got 5.5$"):
        params(**{field: 5.5})
    with pytest.raises(ValueError, match=f"option {field} must be int, got True$"):
        params(**{field: True})


def test_numpy_scalars_become_python_options() -> None:
    c = make_controller("sensor", hidden=np.int64(6), max_reach=np.float32(80),
                        wall_sensors=np.bool_(False))
    assert c.options()["hidden"] == 6 and type(c.options()["hidden"]) is int
    assert type(c.options()["max_reach"]) is float and type(c.options()["wall_sensors"]) is bool
    assert c.genome_size == make_controller("sensor", hidden=6, wall_sensors=False).genome_size
    field = ForceFieldParams(width=np.int32(400))
    assert field.width == 400.0 and type(field.width) is float


@pytest.mark.parametrize("kind", ["sensor", "newtonian", "open-loop", "action-sequence",
                                  "force-field"])
def test_a_population_of_the_wrong_shape_or_size_is_one_line(kind: str) -> None:
    """Genomes of another width are refused by ``mutate`` as ``bind`` refuses them (numpy's
    broadcast error, or none at all, before); nested lists pass as arrays do; a count of
    individuals must be a whole number."""
    controller = make_controller(kind)
    rng = np.random.default_rng(0)
    wrong = np.zeros((4, 3))
    shape = rf"^{kind}: genomes must have shape \(n, {controller.genome_size}\), got \(4, 3\)$"
    with pytest.raises(ValueError, match=shape):
        controller.mutate(wrong, rng)
    with pytest.raises(ValueError, match=shape):
        controller.bind(wrong, np.zeros(2, np.int64))
    genomes = controller.initial_population(2, rng)
    assert controller.mutate(genomes.tolist(), rng).shape == genomes.shape
    controller.bind(genomes.tolist(), np.array([0, 1, 1]))
    for count in (-1, 2.5, True):
        with pytest.raises(ValueError, match=r"^n: must be an integer >= 0, got "):
            controller.initial_population(count, rng)  # type: ignore[arg-type]
