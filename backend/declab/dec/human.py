"""The human-like DEC parameter sets: fitted to the Freiburg human FRFs.

One set per body (SIP, DIP, humanoid), fitted (2026-12-15) to the Freiburg
normal subjects' 1 deg PRTS tilt FRFs (leg and trunk in space), every value
inside its physiological range (:mod:`declab.dec.physiology`), sequentially:
the eyes-closed FRFs with :func:`declab.fit.fit_parameters` (least squares
and differential evolution over the servo, passive, delay, muscle and
estimate parameters, the hip's controlled variable compared), then, with
everything else fixed, the visual weights, threshold and delay on the
eyes-open FRFs (only the vision switch differs between the conditions). The
humanoid takes the DIP's ankle and hip; the SIP was fitted on its own.
Then (2026-12-23, issue 22) the DIP's loop delays were refitted per joint
within the per-joint delay ranges of :mod:`declab.dec.physiology` (the hip's
servo and DEC loops shorter than the ankle's), jointly on the eyes-closed
and eyes-open 1 deg FRFs (``benchmarks/human_likeness.py --fit dip``,
:func:`declab.identification.identify`, 8 parameters, 35 points from a
short-hip start): ankle servo 120 ms against estimates 182.5 ms (DEC's split
kept), hip servo 28 ms against estimates 102 ms. The same fit's hip gains
(a passive hip stiffness of 1.14 m g h, kp 0.77) were not adopted: that stiff
passive hip resists the voluntary trunk lean of the paper's Fig. 4 (1.2 of
the 4 deg asked) and makes the trunk sway most in Fig. 3; the hip keeps its
earlier gains and muscle lag. Then (2026-12-24, issue 22) every module of
the three sets reweights its tilt estimate with the stimulus
(:data:`REWEIGHTING`; the tilt gains are the weights at rest), and vision is a
space reference of every module's orientation
(:mod:`declab.dec.estimates.vision`). The DIP's visual weights, threshold
and delay were refitted for it on the eyes-open 1 deg FRFs (``declab fit
--vision open``, 4 parameters, 34 points, started from a grid point of the
two weights, ankle 0.45 / hip 0.65: the fit started at the earlier values
stayed near them with the delay on its 100 ms bound): ankle 0.6757 ->
0.5766, hip 0.7818 -> 0.7089, threshold 0.0546 -> 0.0661 deg, delay 108.2 ->
103.0 ms (2.0 % of its range above the lower bound); eyes-open scores
leg / trunk 0.343 / 0.885 -> 0.290 / 0.850 (4 cycles; main before the
change: 0.306 / 0.934). Then (2026-12-24, issue 22, the trunk's loop) the
DIP's hip and ankle were refitted jointly on the eyes-closed and eyes-open
1 deg FRFs (``benchmarks/human_likeness.py --fit dip``, 14 parameters, 159
points, 4 cycles, from a short-hip start with the hip's passive damping off
its 0.4 bound): a short hip loop (servo 69 ms, estimates 87 ms, muscle lag
13 ms, passive damping 0.076 m g h; the fit wants no passive hip stiffness,
which the hip could now carry about its set point, ``passive_set_point``,
without resisting Fig. 4's lean) against a long ankle loop (servo 117.5 ms,
estimates 155 ms, muscle lag 96 ms); the hip's tilt weight at rest 0.99 was
set to 0.97 (off its bound). A 21-parameter refit from there found no better
point. With it the gravity estimates of the DIP and humanoid reweight with
the stimulus as the tilt estimates do (``reweight_gravity``; at rest
:data:`GRAVITY_AT_REST`, the fitted 0.3 at 1 deg), which makes Fig. 3
under-compensated with the human set. Eyes-closed leg / trunk 0.113 / 0.411
-> 0.153 / 0.242, eyes open 0.290 / 0.856 -> 0.265 / 0.549 (4 cycles).
Then (2026-12-24) a refit from a stiff-passive-hip basin (hip passive
stiffness 0.69 m g h, hip loop 47 / 83 ms, ankle 118 / 154.5 ms): eyes closed
0.146 / 0.215, eyes open 0.181 / 0.556 (6 cycles), whose Fig. 4 COM ran
1.48 cm forward. Then (2026-12-24, issue 22 item 5) the DIP's 24 parameters
were refitted from there jointly on the two 1 deg conditions and the
published behaviour targets (``benchmarks/human_likeness.py --fit dip``,
``--targets amplitude,figures``: amplitude bands, the paper's Figs. 3 and 4
with the human set; 149 points, 269 s on 2 loaded cores; objective 5.64 ->
1.48): Fig. 4 COM 1.48 -> 0.90 cm, Fig. 3 shank / thigh / trunk 0.80 / 0.75
/ 0.46 -> 0.59 / 0.57 / 0.37, eyes closed 0.146 / 0.215 -> 0.160 / 0.249,
eyes open 0.181 / 0.556 -> 0.154 / 0.357 (preset seed 1; seeds 2 and 3:
0.157 / 0.364, 0.148 / 0.359), 8 deg leg ratio 0.24 -> 0.13. Within 2 % of
a bound (ranges: :mod:`declab.dec.physiology`): ankle passive damping
(0.0005 of 0-0.15), ankle servo delay (119.3 of 40-120 ms), ankle tilt
weight (0.207 of 0.2-1), tilt threshold (0.0029 of 0-0.5 deg), visual delay
(101.3 of 100-250 ms), hip estimate delay (81 of 80-200 ms), hip tilt
weight (0.99 of 0.2-1): the fit presses them (the FRF misfit is large);
each bound's reason (physical, structural, measured or a lab choice) is in
the physiology table and in the fit's bound report
(:func:`declab.identification.bounds.human_set_bounds`).
Then (2026-12-24, issue 22) the SIP, with its gravity gain held at the
earlier fit's 0.3245 (fitted freely the gain goes to the lowest value allowed,
0.153 of the range's 0.15 or 0.2 of a user bound 0.2-1, a bound with no
recorded physiological reason): its 13 other parameters fitted jointly on
the two 1 deg conditions and the amplitude targets, the eyes-closed
condition counted twice (the targets are EC <= 0.07 against EO <= 0.12;
counted once the fit ends at EC / EO 0.074 / 0.111, three times at 0.062 /
0.123): ``benchmarks/human_likeness.py --fit sip --targets amplitude
--starts 1 --ec-weight 2`` with the 13 as ``--params``, from a set between
the once-counted fit (175 points, 409 s on 2 loaded cores) and an
eyes-closed-only fit; 61 points, 55 s. ``declab fit --ec-weight 2`` (the
condition's weight in the library, ``Condition.weight``) started from it
stays on it (docs/physiology.md). Scores (``benchmarks/human_likeness.py
--bodies sip``, 6 cycles, noise seed 1; seed 2 in brackets): eyes closed
0.075 -> 0.067 (0.068), eyes open 0.178 -> 0.119 (0.1195), leg gain over
0.05-0.4 Hz relative to 1 deg 1.10 / 0.84 / 0.64 / 0.50 -> 1.20 / 0.73 /
0.52 / 0.39 at 0.5 / 2 / 4 / 8 deg, 8 deg gain 1.22 -> 0.945 deg/deg.
Within 2 % of a bound: the visual threshold (0.0004 deg, lower bound 0:
structural, no dead zone) and delay (100.0 ms, lower bound 100: measured).
Provenance,
scores, limits and the validation on other conditions: ``docs/physiology.md``.

Values are in the library's units (SI; servo and passive gains as fractions
of the module's m g h), as changes to the paper's defaults
(:func:`declab.dec.params.paper_module_params`). Chains of 4-6 links take
the humanoid's values for their ankle and knee; the 4-link chain keeps the
paper's hip (since the joint fit of 2026-12-24: with the fitted hip its trunk
and head-neck fell in quiet stance at about 5 s). Chains of 5 and 6
links, whose trunk is split into lumbar (thoracic) and neck modules with
the paper's values, keep the paper's hip: the fitted hip loop
(short, without passive stiffness) was fitted for one rigid trunk and
makes their light lowest trunk segment unstable (quiet stance: the 5-link
COM swayed 6.7 cm, the 6-link fell at 6 s; ``tests/test_stance.py``).
"""

from __future__ import annotations

from typing import Any

from declab.dec.params import Target

__all__ = ["HUMAN_SETS", "human_changes"]

_DEG = 3.141592653589793 / 180.0

#: Stimulus-dependent reweighting (issue 22; :mod:`declab.dec.estimates.reweighting`),
#: one time constant and one half-way velocity for every module of every body.
#: With it the tilt gains below are the weights *at rest*: each was set so that
#: the weight reached at the 1 deg PRTS (rms platform velocity 0.365 deg/s plus
#: the presets' sensor noise, about 0.385 deg/s) equals the eyes-closed fit's
#: gain (ankle 0.6241 -> 0.5685, hip 0.8283 -> 0.8029, humanoid knee 0.75 ->
#: 0.713; the SIP's 0.3075 -> 0.25, its 1 deg score 0.077 -> 0.075; the SIP's
#: weight at rest was refitted since, module docstring), so the
#: 1 deg behaviour stays the fitted one and the gains fall with amplitude
#: (DIP 8 deg / 1 deg leg gain 0.75 -> 0.42).
REWEIGHTING: dict[str, Any] = {
    "reweighting": True,
    "reweight_time": 15.0,
    "reweight_velocity": 1.0 * _DEG,
}

#: The gravity estimate's gain at rest of the DIP's and humanoid's modules
#: with ``reweight_gravity``: the 1 deg PRTS (rms velocity about 0.385 deg/s,
#: s / (s + v_half^2) = 0.129) reweights it to the eyes-closed fit's 0.3.
GRAVITY_AT_REST = 0.196

#: ``{body: {joint: changes}}`` (``ModuleParams.with_updates`` keywords).
HUMAN_SETS: dict[str, dict[str, dict[str, Any]]] = {
    "sip": {
        "ankle": {
            "kp": 0.90673,
            "kd": 0.44211,
            "ki": 0.1121,
            "passive_k": 0.33086,
            "passive_d": 0.022068,
            "servo_delay": 0.094497,
            "muscle_lowpass": 0.065644,
            **REWEIGHTING,
            "tilt": {"gain": 0.67963, "threshold": 0.30988 * _DEG, "delay": 0.17297},
            "gravity": {"gain": 0.3245, "delay": 0.17297},  # held, not fitted (docstring)
            "acceleration": {"delay": 0.17297},
            "contact": {"delay": 0.17297},
            "vision": {"gain": 0.35172, "threshold": 0.00044258 * _DEG, "delay": 0.10002},
        },
    },
    "dip": {
        "ankle": {
            "kp": 1.003,
            "kd": 0.4613,
            "ki": 0.073,
            "passive_k": 0.1317,
            "passive_d": 0.0005,
            "servo_delay": 0.1193,
            "muscle_lowpass": 0.0757,
            **REWEIGHTING,
            "reweight_gravity": True,
            "tilt": {"gain": 0.2072, "threshold": 0.0029 * _DEG, "delay": 0.1539},
            "gravity": {"gain": 0.1848, "delay": 0.1539},
            "acceleration": {"delay": 0.1539},
            "contact": {"delay": 0.1539},
            "vision": {"gain": 0.3616, "threshold": 0.0172 * _DEG, "delay": 0.1013},
        },
        "hip": {
            "target": Target.LINK_SPACE,
            "kp": 0.7775,
            "kd": 0.4643,
            "ki": 0.05,
            "passive_k": 0.5747,
            "passive_d": 0.0411,
            "passive_set_point": True,
            "servo_delay": 0.0508,
            "muscle_lowpass": 0.0078,
            **REWEIGHTING,
            "reweight_gravity": True,
            "tilt": {"gain": 0.9899, "threshold": 0.0029 * _DEG, "delay": 0.081},
            "gravity": {"gain": 0.4424, "delay": 0.081},
            "acceleration": {"delay": 0.081},
            "contact": {"delay": 0.081},
            "vision": {"gain": 0.153, "threshold": 0.0172 * _DEG, "delay": 0.1013},
        },
    },
}
# The humanoid: the DIP's ankle and hip; its knee keeps the paper's stiffened
# servo but shares the body's delays, muscle dynamics and visual reference.
HUMAN_SETS["humanoid"] = {joint: dict(HUMAN_SETS["dip"][joint]) for joint in ("ankle", "hip")}
HUMAN_SETS["humanoid"]["knee"] = {
    **REWEIGHTING,
    "reweight_gravity": True,
    "servo_delay": 0.120,
    "muscle_lowpass": 0.100,
    "tilt": {"gain": 0.713, "delay": 0.150},
    "gravity": {"gain": 0.770, "delay": 0.150},  # 0.8 (the paper's) at 1 deg
    "acceleration": {"delay": 0.150},
    "contact": {"delay": 0.150},
    "vision": dict(HUMAN_SETS["dip"]["ankle"]["vision"]),
}


#: Chains whose trunk has DEC modules of its own above the hip (their hip keeps
#: the paper's values). The 4-link chain (head-neck module on the trunk) joined
#: with the joint fit of 2026-12-24: with the fitted hip its trunk and head
#: oscillated and fell in quiet stance at about 5 s (``tests/test_stance.py``).
_SEGMENTED_TRUNK = ("4-link", "5-link", "6-link")


def human_changes(body: str, joint: str) -> dict[str, Any]:
    """The fitted changes for ``joint`` of ``body`` (empty: the paper's values)."""
    table = HUMAN_SETS.get(body)
    if table is None and body.endswith("-link"):
        if joint == "hip" and body in _SEGMENTED_TRUNK:
            return {}  # the paper's hip under a segmented trunk (module docstring)
        table = HUMAN_SETS.get("humanoid")
    changes = (table or {}).get(joint, {})
    return {k: (dict(v) if isinstance(v, dict) else v) for k, v in changes.items()}
