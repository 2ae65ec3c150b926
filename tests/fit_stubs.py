"""The analytic stand-in's pieces shared by the identification tests
(``test_identification_options.py``, ``test_identification_weight.py``): a
short SIP PRTS spec and the FRF an evaluation reports. (``tests/`` is on
``sys.path``: pytest puts the root conftest's folder there.)"""

from __future__ import annotations

import numpy as np

from declab.spec import ExperimentSpec

__all__ = ["ONES", "F", "sip_spec"]

#: The stand-in's FRF frequencies (Hz) and its unit gain there.
F = np.array([0.1, 0.5, 1.0])
ONES = np.ones(F.size, dtype=np.complex128)


def sip_spec(vision: str) -> ExperimentSpec:
    """A 60 s SIP trial on a 1 deg PRTS (3 cycles), seed 7, eyes ``vision``."""
    return ExperimentSpec.model_validate(
        {
            "body": {"chain": "sip"},
            "vision": vision,
            "duration_s": 60.0,
            "seed": 7,
            "controller": {"modules": {"ankle": {"kp_mgh": 1.45, "vision": {"gain": 0.6}}}},
            "stimuli": [{"protocol": "support_tilt_prts", "peak_to_peak_deg": 1.0, "cycles": 3}],
        }
    )
