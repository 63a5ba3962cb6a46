"""Who drives: the paper's controllers over a population, and saved drivers.

``agents.load_driver(path).act(observation)`` drives one car; ``agents.make_controller(kind)``
builds a population controller of a kind named in :mod:`agents.registry`.
"""

from agents.action_sequence import ActionSequenceController, ActionSequenceParams
from agents.base import Controller, Driver, Observation, Policy
from agents.files import DriverFileError, load_driver, save_driver
from agents.force_field import ForceFieldController, ForceFieldParams
from agents.mlp import MLP, NeuralController
from agents.newtonian import NewtonianController, NewtonianParams
from agents.open_loop import OpenLoopController, OpenLoopParams
from agents.registry import cli_controller, make_controller, names
from agents.scripted import PurePursuitDriver
from agents.sensor_driver import RACE_PARAMS, SensorDriver, SensorDriverParams

__all__ = [
    "MLP",
    "RACE_PARAMS",
    "ActionSequenceController",
    "ActionSequenceParams",
    "Controller",
    "Driver",
    "DriverFileError",
    "ForceFieldController",
    "ForceFieldParams",
    "NeuralController",
    "NewtonianController",
    "NewtonianParams",
    "Observation",
    "OpenLoopController",
    "OpenLoopParams",
    "Policy",
    "PurePursuitDriver",
    "SensorDriver",
    "SensorDriverParams",
    "cli_controller",
    "load_driver",
    "make_controller",
    "names",
    "save_driver",
]
