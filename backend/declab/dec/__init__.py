"""The DEC controller: modules, their ports (Tables I/II) and the chain that wires them.

The controller never imports MuJoCo: it sees a sensor vector and its neighbours'
ports only.
"""

from declab.dec.chain import DecChain, upright_mgh
from declab.dec.module import DecModule
from declab.dec.params import ESTIMATES, EstimateParams, ModuleParams, Target, default_module_params
from declab.dec.ports import DownPort, ModuleTorques, Proprioception, UpPort, Vestibular

__all__ = [
    "ESTIMATES",
    "DecChain",
    "DecModule",
    "DownPort",
    "EstimateParams",
    "ModuleParams",
    "ModuleTorques",
    "Proprioception",
    "Target",
    "UpPort",
    "Vestibular",
    "default_module_params",
    "upright_mgh",
]
