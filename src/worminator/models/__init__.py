"""Neuron models, registered by name, swappable and mixable per population.

A model is a set of pure step functions over parameter and state arrays (see ``base.py``);
``get_model(name)`` returns the registered model, ``available_models()`` lists them.
Shipped: ``busbice`` (Busbice 2014's discrete integrate-and-fire, integer-exact) and
``lif`` (leaky integrate-and-fire with exact exponential integration).
"""

from worminator.models.base import NeuronModel, available_models, get_model, register_model
from worminator.models.busbice import BusbiceModel, BusbiceParams
from worminator.models.lif import LIFModel, LIFParams

__all__ = [
    "BusbiceModel",
    "BusbiceParams",
    "LIFModel",
    "LIFParams",
    "NeuronModel",
    "available_models",
    "get_model",
    "register_model",
]
