"""The model the console uses with its simulated givers: trained on other SYNTHETIC givers.

The shipped model learnt the 25 real kinesthetic demonstrations. The simulated givers reach
differently (a minimum-jerk reach from the hip to an OTP that follows the thesis' study
statistics), and with the shipped model their integrated OTP was 0.18-0.33 m off at 30-50 %
of the reach, wherever the givers stood (also where the demonstrations' giver stood): the
first thing a newcomer saw said the method does not work. A model trained on other simulated
givers (a different seed, so none of the shown givers is in its training set) is 1-3 cm off
on them. It is labelled SYNTHETIC wherever it is named; real sources use the shipped model.
"""

from __future__ import annotations

import copy
import functools

from estimators.io.model_folder import HandoverModel
from estimators.learning.training import train_model
from estimators.synthetic.synthetic_giver import synthesize_dataset

SIM_MODEL_NAME = "synthetic givers (SYNTHETIC training data)"
SIM_MODEL_SEED = 1000  # the simulated source uses seeds from 0: no shown giver is in the training set
SIM_MODEL_GIVERS = 30


@functools.cache
def _trained() -> HandoverModel:
    recordings = synthesize_dataset(SIM_MODEL_GIVERS, SIM_MODEL_SEED, robot_demo=True)
    model = train_model(recordings, name=SIM_MODEL_NAME, seed=0)
    model.info["synthetic"] = True
    model.info["note"] = (
        f"trained at start on {SIM_MODEL_GIVERS} SYNTHETIC givers (seed {SIM_MODEL_SEED}) for the simulated source"
    )
    return model


def sim_model() -> HandoverModel:
    """The synthetic-givers model (trained once per process, ~2 s; a fresh copy each call)."""
    return copy.deepcopy(_trained())


def is_sim_model(model: HandoverModel) -> bool:
    return model.name == SIM_MODEL_NAME and bool(model.info.get("synthetic"))


__all__ = ["SIM_MODEL_NAME", "is_sim_model", "sim_model"]
