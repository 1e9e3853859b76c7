"""Imported once by the forkserver of a study's local workers (:func:`rover_sim.study.prestart`):
loads the kernels of the base scenario its environment names (``ROVER_SIM_STUDY_WARM``), so that
every worker forked from the server starts with them loaded."""
import json
import os

from .study import WARM_ENV, warm

if os.environ.get(WARM_ENV):
    warm(json.loads(os.environ[WARM_ENV]))
