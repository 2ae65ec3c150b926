"""The biped's four-bar module's named variants (issue 23): the frontal
changes to the sagittal humanoid's values and the ``BipedDec`` keyword
arguments each option comes with (:class:`~declab.biped.controller.BipedDec`
reads them; re-exported there).

The default, :data:`RATE_FOUR_BAR` (the servo's rate term), goes with the
default, soft contacts (:data:`~declab.biped.model.CONTACT`);
:data:`SPACE_DAMPED_STANCE` with the stiff ones (:data:`~declab.biped.model.
STIFF_CONTACT`), which is not the default (``benchmarks/biped_contacts.md``,
"The switch tried": lesson 8's lever, the four-bar's tilt gain, stops
working). Figures: ``benchmarks/biped_contacts.md``.
"""

from __future__ import annotations

from typing import Any

__all__ = [
    "FOUR_BARS",
    "FRONTAL_CHANGES",
    "LOW_RATE_FOUR_BAR",
    "RATE_FOUR_BAR",
    "SPACE_DAMPED_FOUR_BAR",
    "SPACE_DAMPED_STANCE",
    "TILT_GATED_STANCE",
]

#: Changes to the sagittal values for the frontal modules: the four-bar's
#: passive damping 0.45 instead of 0.05 (normalised by m g h). Tuned here, not
#: from human data. With the hips alone (``hip_share = 1``, before issue 23)
#: a 6 cm weight shift overshot until one foot unloaded (a fall at 2.6 s) and
#: the servo damping was raised too (kd 0.8); with the ankles' share
#: (:func:`~declab.biped.frontal.hip_share_for`) that kd rocks the feet (a
#: 10-20 Hz oscillation of the loads between them and a fall 2.7 s into a
#: 4 deg roll tilt, measured) and the sagittal kd 0.35 stands every preset.
#: The passive damping (measured on 1.5 deg roll at 0.6 Hz with 1.5 deg pitch
#: at 0.8 Hz): 0.05 falls at 1.6 s, 0.3 and 0.6 lift a foot for an instant,
#: 0.45 keeps both feet loaded (>= 6 N).
FRONTAL_CHANGES: dict[str, dict[str, float]] = {"ankle_roll": {"passive_d": 0.45}}
#: An option for the stiff contacts (:data:`~declab.biped.model.STIFF_CONTACT`,
#: issue 23), the ``frontal`` overrides of a four-bar module without its
#: servo's rate term: pass with ``hip_limit=True``. ``kd`` 0 (the rate term
#: ``kd (sp' - y')`` acts on the sway relative to the rolling support, and its
#: tilt correction ``-kd tilt'`` comes 120 ms late with gain 0.75: at 1 Hz
#: ``kd w`` = 2.2 against ``kp`` 0.87, so the servo rocks the legs with the
#: platform, the COM sways 2.2 cm and a foot lifts each cycle); the tilt
#: estimate low-passed with 0.5 s (the velocity before its integration, eq. 6:
#: gain 0.30 at 1 Hz, 0.99 at the presets' 0.08 Hz); ``ki`` 0.1 (0.05: with
#: the stiff contacts the 7 cm voluntary weight shift stops at 6.7 cm, 78.6 %
#: of the load, where the soft contacts overshot to 7.7 cm); the passive
#: damping (0.45, no delay) is then the sway's only damping. Tuned here, not
#: from human data. Measured (``benchmarks/biped_contacts.md``, "The four-bar
#: without its rate term"): under 2 deg at 1 Hz roll the soles move 2.7 mm
#: (all in the fade-in; 162 mm without the option) and the lighter foot keeps
#: >= 20 N 100 % of the time; the 180-200 N lateral and 175-200 N forward
#: step pushes end standing with <= 1.4 mm of loaded contact-point slip. Not
#: the default: without that damping a 150 N lateral push that the default
#: stands (COM 6.3 cm out, back within 0.6 cm) rocks the body from foot to
#: foot until it has shuffled 43 cm sideways in 5 s (with stepping: a step at
#: 4.2 s).
LOW_RATE_FOUR_BAR: dict[str, dict[str, Any]] = {
    "ankle_roll": {"kd": 0.0, "ki": 0.1, "tilt": {"lowpass": 0.5}}
}
#: :data:`LOW_RATE_FOUR_BAR` with the sway damped in space instead
#: (:attr:`~declab.dec.params.ModuleParams.space_kd`, issue 23): ``space_kd``
#: 0.7 m g h s on the rate in space of the COM above the four-bar (the
#: down-channelled vestibular rate, eqs. 4-6, raw: no threshold, gain or
#: integration), 60 ms late (the vestibulospinal short latency, 54 ms in
#: the soleus; the tilt path's rate came 120 ms late). A support rolling
#: under a body still in space gives it no torque, so it does not rock the
#: legs with the platform as ``kd``'s tilt correction did. Pass with
#: ``hip_limit=True``. Tuned here, not from human data (swept: 0.2-1.2,
#: 60/100 ms; ``benchmarks/biped_contacts.md``, "The four-bar damped in
#: space"). Measured with the stiff contacts: under 2 deg at 1 Hz roll the
#: soles move 0.2 mm in 12 s, the lighter foot keeps >= 20 N all the time,
#: and the 150 N lateral push that the low-rate option shuffled 43 cm
#: stands (COM 5.2 cm out, back within 1.4 cm), the standing limit rises
#: to 175-180 N (the XcoM at the polygon's edge). The passive stiffness acts
#: about the set point (``passive_set_point``: the 7 cm weight shift loads
#: the foot 81.6 %, 78.1 % without); with no voluntary movement it changes
#: nothing. Not the default: the 180 N lateral step push falls after its
#: second step (3.8 s), the 200 N lateral one at 4.2 s and the 200 N forward
#: one at 4.9 s, which the default four-bar and the low-rate option stand
#: (see the benchmark's notes); :data:`SPACE_DAMPED_STANCE` stands them.
SPACE_DAMPED_FOUR_BAR: dict[str, dict[str, Any]] = {
    "ankle_roll": {
        **LOW_RATE_FOUR_BAR["ankle_roll"],
        "space_kd": 0.7,
        "space_delay": 0.06,
        "passive_set_point": True,
    }
}
#: The ``BipedDec`` keyword arguments of :data:`SPACE_DAMPED_FOUR_BAR` with
#: ``hip_limit`` and the initial stance told from the new one (the same,
#: bit for bit, as ``four_bar="space_damped"`` with these three keywords): in
#: the trial's initial, side-by-side stance the four-bar as
#: :data:`SPACE_DAMPED_FOUR_BAR`; once a reactive step has begun, the damping
#: in space off (``space_damping="initial"``: the vestibular stabilisation
#: of quiet stance is interrupted to step, :func:`~declab.biped.frontal.
#: space_damping_gate`) and the legs' rates the loaded leg's (``leg_rates=
#: "loaded_after_step"``: the legs no longer a parallelogram, the one that
#: carries the body is the one whose rate in space matters). Either alone
#: leaves the 200 N lateral step push falling (3.3 / 3.7 s, reference
#: engine); together the 180-220 N lateral and 175-200 N forward step pushes
#: end standing over 7 s, and a trial without a step is
#: :data:`SPACE_DAMPED_FOUR_BAR`'s to the bit (``benchmarks/
#: biped_contacts.md``, "The four-bar damped in space, gated").
SPACE_DAMPED_STANCE: dict[str, Any] = {
    "frontal": SPACE_DAMPED_FOUR_BAR,
    "hip_limit": True,
    "leg_rates": "loaded_after_step",
    "space_damping": "initial",
}
#: :data:`SPACE_DAMPED_STANCE` with the tilt estimate's 0.5 s low-pass
#: gated like the damping in space (``tilt_lowpass="after_step"``,
#: :func:`~declab.biped.frontal.tilt_lowpass_gate`): the paper's unfiltered
#: estimate in the initial stance, the low-pass (starting from rest) once a
#: reactive step has begun. Measured with the stiff contacts: lesson 8's
#: lever back (the tilt gain 0.75 -> 1 takes the COM's roll from 0.444 to
#: 0.369 of the platform's; 0.612 -> 0.604 with the low-pass throughout),
#: the soles within 0.25 mm under 60 s of 2 deg at 1 Hz roll, and the
#: 180-220 N lateral and 200 N forward step pushes standing (180 N lateral:
#: 1.11 mm of loaded penetration, 23.6 mm without any low-pass). Not the
#: default: the stance-width hip share stops rising at 40 cm (0.892 ->
#: 0.886; ``benchmarks/biped_contacts.md``, "The tilt low-pass gated").
TILT_GATED_STANCE: dict[str, Any] = {**SPACE_DAMPED_STANCE, "tilt_lowpass": "after_step"}
#: ``BipedDec(four_bar=...)``: the four-bar module's values, each the
#: changes to the sagittal ankle's values (:data:`FRONTAL_CHANGES` included)
#: that a ``frontal`` override (a spec's ``ankle_roll``) then changes again.
#: ``"rate"`` (the default): the four-bar with its servo's rate term
#: (:data:`RATE_FOUR_BAR`); ``"space_damped"``: :data:`SPACE_DAMPED_FOUR_BAR`'s.
#: With the keyword defaults, the one place a switch of the biped's default
#: four-bar (issue 23) would change.
FOUR_BARS: dict[str, dict[str, Any]] = {
    "rate": dict(FRONTAL_CHANGES["ankle_roll"]),
    "space_damped": {
        **FRONTAL_CHANGES["ankle_roll"],
        **SPACE_DAMPED_FOUR_BAR["ankle_roll"],
    },
}
#: The ``BipedDec`` keyword arguments of the biped's default four-bar, named:
#: the servo's rate term, no limit on the hips' torque, the legs' mean rates,
#: the damping in space (none here) in any stance. With the soft contacts
#: (:data:`~declab.biped.model.CONTACT`) it stands every preset; with the
#: stiff ones the 2 deg, 1 Hz roll tilt unloads a foot each cycle and the
#: feet walk 13-20 cm in 12 s (``benchmarks/biped_contacts.md``). The options
#: above that are ``frontal`` overrides (:data:`LOW_RATE_FOUR_BAR`,
#: :data:`SPACE_DAMPED_FOUR_BAR`) change it; a test or benchmark that needs
#: "the four-bar that rocks" whatever the default becomes passes
#: ``**RATE_FOUR_BAR``.
RATE_FOUR_BAR: dict[str, Any] = {
    "four_bar": "rate",
    "hip_limit": False,
    "leg_rates": "mean",
    "space_damping": "any",
}
