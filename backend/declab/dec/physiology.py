"""Physiological ranges of the DEC parameters, with their sources: one table.

Every default and every fitted parameter of a human-like parameter set must
lie inside the range given here (``tests/test_physiology.py`` checks the
shipped sets; :mod:`declab.identification` uses the ranges as the bounds and
the typical values as the centres of its priors). Values are in the spec's
edge units (gains as fractions of the module's m g h, delays in ms,
thresholds in deg or deg/s, weights 1).

Sources (short keys in :attr:`PhysiologicalRange.source`):

* **Peterka 2002**: R. J. Peterka, Sensorimotor integration in human postural
  control, J. Neurophysiol. 88:1097-1118. Independent-channel fits to PRTS
  support-tilt FRFs: active stiffness K_P 1.1-1.6 m g h (mean about 1.25),
  damping K_D 0.3-0.45 m g h s, integral K_I 0-0.3 m g h/s, lumped delay
  150-200 ms, proprioceptive weight 0.3-0.8 with eyes closed (falling with
  amplitude), visual weight 0.1-0.4 with eyes open at small amplitudes.
* **Cenciarini & Peterka 2006**: J. Neurophysiol. 95:2733-2750: the lumped
  delay splits into a shorter sensory and a longer central part.
* **Loram & Lakie 2002**: J. Physiol. 545:1041-1053: intrinsic ankle
  stiffness about 0.9 of the toppling torque per angle (upper bound);
  **Casadio et al. 2005** (Clin. Biomech. 20:1116) about 0.64; Peterka 2002
  and the paper (Sec. II.A) about 0.1-0.2 of m g h (lower range).
* **Nashner 1976 / Diener et al. 1984**: short- and medium-latency stretch
  reflexes of the leg muscles 40-120 ms (the paper: about 60 ms at the ankle).
* **Paper**: Lippi, Mergner, Hettich (the DEC paper, Sec. II-V): lumped delay
  about 180 ms, human-like gains below 1, tilt threshold 0.18 deg/s after
  Maurer et al. 2006.
* **Benson 1989 / Mergner 2009**: vestibular rotation-velocity thresholds
  0.1-0.5 deg/s; **Mergner et al. 2009** (J. Neurophysiol. 101:2863) and
  **Assländer & Peterka 2014** (J. Neurophysiol. 111:1852): visual space
  reference, position thresholds up to about 0.5 deg, visual delays
  100-250 ms.
* **Hettich et al. 2014**: G. Hettich, L. Assländer, A. Gollhofer,
  T. Mergner, Hum. Mov. Sci. 37:123-146: separate DEC modules for hip and
  ankle reproduce human hip-ankle coordination under support tilt. The hip
  rows are a lab choice after it (servo gains of the order of the hip's own
  m g h, as the paper's P ~ m g h rule), not values read from that study.
* **Conduction distance** (hip loop shorter than the ankle's; issue 22): the
  hip and trunk muscles are served by lumbar and sacral segments at about
  half the ankle muscles' nerve length from the cord, and the vestibular and
  proprioceptive signals of the hip module need not travel to the feet and
  back, so both the hip's servo loop and its lumped DEC loop are shorter than
  the ankle's (paper Sec. II.A: about 60 ms servo and 180 ms lumped, both
  *at the ankle*). The hip delay rows (servo 20-80 ms, estimates 80-200 ms)
  are a lab choice on that ground, keeping DEC's split (servo shorter than
  the estimates) at each joint; no study measured them in a DEC module.
* **Morasso et al. 2019**: P. Morasso, A. Cherif, J. Zenzeri, PLoS ONE
  14:e0213870: a double-pendulum stance model whose hip is held by a
  stiffness alone while the ankle is actively controlled; with co-contraction
  (Hettich 2014) it supports a passive hip stiffness up to about twice the
  trunk's m g h.
* **Feldman 1986**: A. G. Feldman, J. Motor Behav. 18:17-54 (the
  equilibrium-point, lambda, model): a voluntary movement shifts the muscles'
  threshold (rest) length, so the spring-like muscle torque acts about the
  commanded posture. With it a passive stiffness acts about the module's
  voluntary set point (``passive_set_point``, the human set's hip), not about
  upright, and a stiff passive hip does not resist a voluntary trunk lean.
* **Loram, Maganaris & Lakie 2007**: J. Physiol. 584:661-675: the passive
  calf muscles' stiffness falls with the rotation's size, from a short-range
  (< 0.2 deg) 67 % of m g h to a long-range 13 % (chordal stiffness about
  rotation^-0.33, 101 % at 0.03 deg to 19 % at 7 deg): a linear passive
  stiffness fitted at 1 deg over-states it at Fig. 3's 4 deg (not modelled).
* **Zajac 1989 / Winter 2009**: F. E. Zajac, Crit. Rev. Biomed. Eng.
  17:359-411; D. A. Winter, Biomechanics and Motor Control of Human
  Movement: muscle activation dynamics as a first-order low-pass, activation
  10-40 ms and deactivation 30-100 ms (the force lags the neural command).
* **Assländer & Peterka 2014** (J. Neurophysiol. 111:1852-1864) and
  **van der Kooij & Peterka 2011** (J. Comput. Neurosci. 30:759): sensory
  reweighting follows a change of the stimulus amplitude over seconds to
  tens of seconds (slower after a high-to-low change); the leaky integral of
  the reweighting (:mod:`declab.dec.estimates.reweighting`) takes 10-20 s.
  Its half-way velocity is ranged so that the weight moves within Peterka
  2002's amplitude series (0.5-8 deg p-p PRTS, rms platform velocities of
  about 0.3-5 deg/s): 0.3-5 deg/s, one value shared by every module.
* **Lab choice**: where no human study pins the value (filters, knee
  stiffening), a range wide enough to keep the simulation stable and narrow
  enough to keep the module's behaviour DEC-like.
"""

from __future__ import annotations

from dataclasses import dataclass

from declab.dec.params import ESTIMATES, ModuleParams
from declab.param_table import MODULE_FIELDS, estimate_fields

__all__ = ["PHYSIOLOGY", "PhysiologicalRange", "edge_values", "physiological_range"]


@dataclass(frozen=True)
class PhysiologicalRange:
    """The allowed range and typical value of one parameter, edge units.

    Attributes:
        field: ``<field>`` or ``<estimate>.<field>`` (spec names, e.g.
            ``kp_mgh``, ``tilt.threshold``, ``*.delay_ms``: any estimate).
        joints: Joints the row applies to (``("*",)``: every joint).
        lower, upper: The physiological range.
        typical: A typical human value (the prior's centre).
        source: Where the range comes from (see the module docstring).
        lower_note, upper_note: Why that bound is where it is, where a
            value may sit on it: a physical limit (no negative damping, a
            weight of at most 1) or a measured one (a delay from conduction
            or reflex latencies), said with its source; empty: a range end
            with no such reason (a fitted value there is reported without
            one, :mod:`declab.identification.bounds`).
    """

    field: str
    joints: tuple[str, ...]
    lower: float
    upper: float
    typical: float
    source: str
    lower_note: str = ""
    upper_note: str = ""

    def contains(self, value: float, tolerance: float = 1e-9) -> bool:
        """Whether ``value`` lies in ``[lower, upper]``."""
        return self.lower - tolerance <= value <= self.upper + tolerance


_ANKLE = ("ankle",)
_HIP = ("hip",)
_UPPER = ("hip", "knee", "lumbar", "thoracic", "neck")

#: The table. The first row matching a joint and a field is the one in force.
PHYSIOLOGY: tuple[PhysiologicalRange, ...] = (
    PhysiologicalRange(
        "kp_mgh",
        _ANKLE,
        0.8,
        1.6,
        1.0,
        "Peterka 2002; paper Sec. II.A",
        lower_note="below Peterka 2002's fitted active stiffness (1.1-1.6 m g h) so that"
        " a passive stiffness may share the load; the physiological limit is the net"
        " kp + passive_k > m g h (Peterka 2002), which the fit enforces as a constraint",
    ),
    PhysiologicalRange("kd_mgh", _ANKLE, 0.05, 0.6, 0.3, "Peterka 2002"),
    PhysiologicalRange("ki_mgh", _ANKLE, 0.0, 0.3, 0.05, "Peterka 2002"),
    PhysiologicalRange(
        "passive_k_mgh", _ANKLE, 0.05, 0.9, 0.15, "Loram & Lakie 2002; Casadio 2005; paper"
    ),
    PhysiologicalRange(
        "passive_d_mgh",
        _ANKLE,
        0.0,
        0.15,
        0.05,
        "Peterka 2002; paper",
        lower_note="0 is the physical limit (a damping is not negative), not a measured"
        " one: the paper's intrinsic damping is about 15 % of the reflexive; at 0 the"
        " servo's kd carries all the damping the FRFs show",
    ),
    PhysiologicalRange(
        "servo_delay_ms", _HIP, 20.0, 80.0, 40.0, "conduction distance; after Hettich 2014"
    ),
    PhysiologicalRange(
        "servo_delay_ms",
        ("*",),
        40.0,
        120.0,
        60.0,
        "Nashner 1976; paper",
        upper_note="physiological: the medium-latency stretch reflexes of the leg muscles"
        " end at about 120 ms (Nashner 1976, Diener 1984); a longer servo loop would"
        " no longer be a reflex",
    ),
    PhysiologicalRange("muscle_lowpass_ms", _HIP, 0.0, 100.0, 40.0, "Zajac 1989; Winter 2009"),
    PhysiologicalRange(
        "muscle_lowpass_ms",
        ("*",),
        0.0,
        100.0,
        40.0,
        "Zajac 1989; Winter 2009",
        upper_note="physiological: muscle deactivation takes at most about 100 ms"
        " (Zajac 1989; Winter 2009)",
    ),
    PhysiologicalRange("kp_mgh", ("hip",), 0.4, 2.5, 1.0, "lab choice after Hettich 2014"),
    PhysiologicalRange("kd_mgh", ("hip",), 0.02, 0.6, 0.3, "lab choice after Hettich 2014"),
    PhysiologicalRange("ki_mgh", ("hip",), 0.0, 0.3, 0.05, "lab choice after Hettich 2014"),
    PhysiologicalRange(
        "passive_k_mgh",
        _HIP,
        0.0,
        2.0,
        0.15,
        "Morasso 2019 (hip held by stiffness); lab choice after Hettich 2014 (co-contraction)",
    ),
    PhysiologicalRange("passive_d_mgh", ("hip",), 0.0, 0.4, 0.05, "lab choice after Hettich 2014"),
    PhysiologicalRange("kp_mgh", _UPPER, 0.4, 2.5, 1.0, "lab choice (as the hip)"),
    PhysiologicalRange("kd_mgh", _UPPER, 0.02, 0.6, 0.3, "lab choice (as the hip)"),
    PhysiologicalRange("ki_mgh", _UPPER, 0.0, 0.3, 0.05, "lab choice (as the hip)"),
    PhysiologicalRange("passive_k_mgh", _UPPER, 0.0, 8.0, 4.0, "lab choice: stiffened joints"),
    PhysiologicalRange("passive_d_mgh", _UPPER, 0.0, 1.0, 0.5, "lab choice: stiffened joints"),
    PhysiologicalRange(
        "reweight_time_s", ("*",), 10.0, 20.0, 15.0, "Assländer & Peterka 2014; lab choice"
    ),
    PhysiologicalRange(
        "reweight_velocity_deg_s", ("*",), 0.3, 5.0, 1.0, "Peterka 2002 amplitude series"
    ),
    PhysiologicalRange(
        "tilt.gain",
        ("*",),
        0.2,
        1.0,
        0.75,
        "Peterka 2002 (1 - W_prop, W_prop <= 0.8); paper",
        lower_note="measured: the largest proprioceptive weight of Peterka 2002's"
        " eyes-closed fits is 0.8 (tilt weight 1 - W_prop >= 0.2)",
        upper_note="1 is the weights' structural limit: the whole weight on the"
        " vestibular space reference (W_prop = 0)",
    ),
    PhysiologicalRange(
        "tilt.threshold",
        ("*",),
        0.0,
        0.5,
        0.18,
        "Benson 1989; Maurer 2006",
        lower_note="0 is the structural limit (no dead zone), below the published"
        " vestibular thresholds (0.1-0.5 deg/s): with the stimulus-dependent"
        " reweighting the fit leaves the amplitude behaviour to the weights,"
        " not to a dead zone",
    ),
    PhysiologicalRange(
        "gravity.gain",
        ("*",),
        0.15,
        1.0,
        0.8,
        "paper Sec. V (human-like < 1); with reweight_gravity the weight at rest "
        "(0.3 and above at the 1 deg PRTS), Peterka 2002",
    ),
    PhysiologicalRange("gravity.threshold", ("*",), 0.0, 0.5, 0.1, "lab choice"),
    PhysiologicalRange("acceleration.gain", ("*",), 0.0, 1.0, 0.3, "paper Sec. III.III"),
    PhysiologicalRange("acceleration.threshold", ("*",), 0.0, 0.5, 0.05, "lab choice"),
    PhysiologicalRange("contact.gain", ("*",), 0.0, 1.0, 0.5, "paper Sec. III.IV"),
    PhysiologicalRange("contact.threshold", ("*",), 0.0, 1.0, 0.2, "lab choice"),
    PhysiologicalRange(
        "*.delay_ms",
        _HIP,
        80.0,
        200.0,
        120.0,
        "conduction distance; after Hettich 2014",
        lower_note="a lab choice from conduction distance (the hip loop shorter than"
        " the ankle's; no study measured it in a DEC module): the shortest lumped hip"
        " loop the lab allows, not a measured limit",
    ),
    PhysiologicalRange(
        "*.delay_ms",
        ("*",),
        150.0,
        220.0,
        180.0,
        "paper Sec. II.A; Peterka 2002",
        lower_note="measured: Peterka 2002's lumped delays of the ankle loop are 150-200 ms",
    ),
    PhysiologicalRange("*.lowpass_ms", ("*",), 0.0, 300.0, 0.0, "lab choice"),
    PhysiologicalRange("vision.gain", ("*",), 0.0, 0.8, 0.3, "Peterka 2002; Assländer 2014"),
    PhysiologicalRange(
        "vision.threshold",
        ("*",),
        0.0,
        0.5,
        0.1,
        "Mergner 2009",
        lower_note="0 is the structural limit (no dead zone on the visual orientation; a"
        " threshold is not negative), at the low end of the published visual position"
        " thresholds (up to about 0.5 deg): a stationary scene's position signal does not"
        " drift, so the visual weight, not a dead zone, sets how much it counts",
    ),
    PhysiologicalRange(
        "vision.delay_ms",
        ("*",),
        100.0,
        250.0,
        180.0,
        "Assländer 2014",
        lower_note="measured: visual delays of the postural loop from 100 ms"
        " (Assländer & Peterka 2014; Mergner 2009)",
    ),
    PhysiologicalRange("vision.lowpass_ms", ("*",), 0.0, 500.0, 0.0, "lab choice"),
)


def physiological_range(joint: str, field: str) -> PhysiologicalRange | None:
    """The row of :data:`PHYSIOLOGY` for ``joint`` and ``field`` (``kp_mgh``,
    ``tilt.gain``, ``vision.delay_ms``, ...), or ``None`` if the table has none."""
    estimate, _, name = field.rpartition(".")
    for row in PHYSIOLOGY:
        if joint not in row.joints and row.joints != ("*",):
            continue
        r_est, _, r_name = row.field.rpartition(".")
        if r_name != name:
            continue
        if r_est == estimate or (r_est == "*" and estimate and estimate != "vision"):
            return row
        if (
            r_est == "*"
            and estimate == "vision"
            and not any(other.field == f"vision.{name}" for other in PHYSIOLOGY)
        ):
            return row
    return None


def edge_values(params: ModuleParams, *, skip_disabled: bool = True) -> dict[str, float]:
    """A module's parameters by their spec names in edge units, the names of
    :data:`PHYSIOLOGY` (``kp_mgh``, ``servo_delay_ms``, ``tilt.gain``,
    ``tilt.threshold`` in deg or deg/s, ``vision.delay_ms``, ...), converted by
    the one table (:mod:`declab.param_table`).

    ``skip_disabled``: leave out the disabled estimates (whose values act on
    nothing); vision is always included (it is switched per experiment).
    """
    out = {f.spec: f.to_edge(getattr(params, f.name)) for f in MODULE_FIELDS if f.spec}
    for name in (*ESTIMATES, "vision"):
        e = getattr(params, name)
        if skip_disabled and name != "vision" and not e.enabled:
            continue
        for f in estimate_fields(name):
            if f.spec:
                out[f"{name}.{f.spec}"] = f.to_edge(getattr(e, f.name))
    return out
