// What the experiment form shows: every field of the spec the form edits, with
// its label, display unit, allowed range (the spec's own bounds, checked again
// by the server), slider range and scale between display and spec units.
//
// `scale` converts spec -> display: the servo gains are fractions of m*g*h in
// the spec (kp_mgh = 0.87) and percent in the form (87 %).

export const PROTOCOLS = {
  support_tilt_sine: {
    label: "Support tilt: sine",
    fields: [
      { key: "amplitude_deg", label: "Amplitude", unit: "deg", min: 0, max: 20, slider: [0, 10], step: 0.1, value: 4 },
      { key: "frequency_hz", label: "Frequency", unit: "Hz", min: 0, max: 10, slider: [0.01, 2], step: 0.01, value: 0.08 },
      { key: "fade_in_s", label: "Fade-in", unit: "s", min: 0, max: 600, slider: [0, 20], step: 0.5, value: 0 },
    ],
  },
  support_tilt_prts: {
    label: "Support tilt: PRTS (pseudo-random)",
    fields: [
      { key: "peak_to_peak_deg", label: "Peak to peak", unit: "deg", min: 0, max: 16, slider: [0.1, 8], step: 0.1, value: 1 },
      { key: "n_states", label: "States", kind: "select", options: [80, 242], value: 80 },
      { key: "state_duration_s", label: "State duration", unit: "s", min: 0, max: 5, slider: [0.05, 1], step: 0.05, value: 0.25 },
      { key: "cycles", label: "Cycles", unit: "", min: 1, max: 100, slider: [1, 12], step: 1, value: 6, integer: true },
    ],
  },
  support_tilt_raised_cosine: {
    label: "Support tilt: raised cosine",
    fields: [
      { key: "amplitude_deg", label: "Amplitude", unit: "deg", min: -20, max: 20, slider: [-10, 10], step: 0.1, value: 2 },
      { key: "duration_s", label: "Rise time", unit: "s", min: 0, max: 60, slider: [0.1, 5], step: 0.1, value: 1 },
    ],
  },
  support_translation_sine: {
    label: "Support translation: sine",
    fields: [
      { key: "amplitude_cm", label: "Amplitude", unit: "cm", min: 0, max: 50, slider: [0, 20], step: 0.5, value: 2 },
      { key: "frequency_hz", label: "Frequency", unit: "Hz", min: 0, max: 10, slider: [0.01, 2], step: 0.01, value: 0.2 },
      { key: "fade_in_s", label: "Fade-in", unit: "s", min: 0, max: 600, slider: [0, 20], step: 0.5, value: 0 },
    ],
  },
  support_translation_prts: {
    label: "Support translation: PRTS",
    fields: [
      { key: "peak_to_peak_cm", label: "Peak to peak", unit: "cm", min: 0, max: 50, slider: [0.5, 20], step: 0.5, value: 2 },
      { key: "n_states", label: "States", kind: "select", options: [80, 242], value: 80 },
      { key: "state_duration_s", label: "State duration", unit: "s", min: 0, max: 5, slider: [0.05, 1], step: 0.025, value: 0.125 },
      { key: "cycles", label: "Cycles", unit: "", min: 1, max: 200, slider: [1, 24], step: 1, value: 12, integer: true },
    ],
  },
  push: {
    label: "Push (force pulse)",
    fields: [
      { key: "amplitude_n", label: "Force (+ forward)", unit: "N", min: -2000, max: 2000, slider: [-300, 300], step: 5, value: 80 },
      { key: "duration_ms", label: "Duration", unit: "ms", min: 0, max: 60000, slider: [10, 1000], step: 10, value: 200 },
      { key: "link", label: "On link", kind: "link" },
      { key: "height_m", label: "Height on link", unit: "m", min: 0, max: 3, slider: [0, 1], step: 0.01, value: 0.4 },
    ],
  },
  voluntary_lean: {
    label: "Voluntary lean",
    fields: [
      { key: "joint", label: "Joint", kind: "joint" },
      { key: "amplitude_deg", label: "Lean (+ forward)", unit: "deg", min: -45, max: 45, slider: [-15, 15], step: 0.5, value: 4 },
      { key: "duration_s", label: "Rise time", unit: "s", min: 0, max: 600, slider: [0.2, 10], step: 0.1, value: 2 },
      { key: "hold_s", label: "Hold, then return", unit: "s", min: 0, max: 3600, slider: [0, 20], step: 0.5, value: null, optional: true },
    ],
  },
  quiet_stance: { label: "Quiet stance (noise only)", fields: [] },
};

export const START_FIELD = { key: "start_s", label: "Starts at", unit: "s", min: 0, max: 3600, slider: [0, 20], step: 0.5, value: 0 };

export const BODY_CHAINS = [
  ["sip", "SIP: single inverted pendulum (1 link)"],
  ["dip", "DIP: double inverted pendulum (legs, trunk)"],
  ["humanoid", "Humanoid: the paper's four-link (feet, shank, thigh, HAT)"],
  ["n_link", "N-link chain (1 to 6 links)"],
];

export const BODY_FIELDS = [
  { key: "height_m", label: "Height", unit: "m", min: 0.5, max: 2.5, slider: [0.5, 2.5], step: 0.01, value: 1.76 },
  { key: "mass_kg", label: "Mass", unit: "kg", min: 10, max: 250, slider: [10, 150], step: 1, value: 76 },
];

export const TRIAL_FIELDS = [
  { key: "duration_s", label: "Duration", unit: "s", min: 0, max: 3600, slider: [1, 120], step: 0.5, value: 10 },
  { key: "seed", label: "Seed", unit: "", min: 0, max: 4294967295, slider: null, step: 1, value: 0, integer: true },
  { key: "fall_angle_deg", label: "Fall when a link leans past", unit: "deg", min: 0, max: 90, slider: [5, 90], step: 1, value: 45 },
  { key: "dt_s", label: "Time step", unit: "ms", scale: 1000, min: 0.1, max: 10, slider: null, step: 0.1, value: 0.001 },
];

// Servo fields of one DEC module. Gains: % of the module's m*g*h.
export const SERVO_FIELDS = [
  { key: "kp_mgh", label: "Kp (P gain)", unit: "% of m·g·h", scale: 100, slider: [0, 300], step: 1 },
  { key: "kd_mgh", label: "Kd (D gain)", unit: "% of m·g·h·s", scale: 100, slider: [0, 200], step: 1 },
  { key: "ki_mgh", label: "Ki (I gain)", unit: "% of m·g·h/s", scale: 100, slider: [0, 100], step: 0.5 },
  { key: "passive_k_mgh", label: "Passive stiffness", unit: "% of m·g·h", scale: 100, slider: [0, 600], step: 1 },
  { key: "passive_d_mgh", label: "Passive damping", unit: "% of m·g·h·s", scale: 100, slider: [0, 100], step: 0.5 },
  { key: "servo_delay_ms", label: "Servo delay", unit: "ms", scale: 1, slider: [0, 300], step: 5 },
];

export const ESTIMATES = [
  ["tilt", "Support tilt", "deg/s"],
  ["gravity", "Gravity", "deg"],
  ["acceleration", "Support acceleration", "deg"],
  ["contact", "Contact force", "deg"],
];

export const ESTIMATE_FIELDS = [
  { key: "gain", label: "Gain", unit: "", scale: 1, slider: [0, 2], step: 0.01 },
  { key: "threshold", label: "Threshold", unit: null, scale: 1, slider: [0, 2], step: 0.01 },
  { key: "lowpass_ms", label: "Low-pass", unit: "ms", scale: 1, slider: [0, 1000], step: 10 },
  { key: "delay_ms", label: "Delay", unit: "ms", scale: 1, slider: [0, 500], step: 5 },
];

export const NOISE_FIELDS = [
  { key: "vestibular_angle_deg", label: "Vestibular angle", unit: "deg", min: 0, max: 10, slider: [0, 1], step: 0.01, value: 0 },
  { key: "vestibular_velocity_deg_s", label: "Vestibular velocity", unit: "deg/s", min: 0, max: 50, slider: [0, 5], step: 0.05, value: 0 },
  { key: "vestibular_acceleration_m_s2", label: "Vestibular acceleration", unit: "m/s²", min: 0, max: 10, slider: [0, 1], step: 0.01, value: 0 },
  { key: "joint_angle_deg", label: "Joint angle", unit: "deg", min: 0, max: 10, slider: [0, 1], step: 0.01, value: 0 },
  { key: "joint_velocity_deg_s", label: "Joint velocity", unit: "deg/s", min: 0, max: 50, slider: [0, 5], step: 0.05, value: 0 },
  { key: "joint_torque_nm", label: "Joint torque", unit: "N·m", min: 0, max: 100, slider: [0, 10], step: 0.1, value: 0 },
  { key: "correlation_ms", label: "Noise time constant (0: white)", unit: "ms", min: 0, max: 10000, slider: [0, 1000], step: 10, value: 0 },
];

// A spec field name that is a protocol tag: pydantic puts it into the `loc` of
// an error inside a discriminated union (stimuli.0.push.amplitude_n).
export const isProtocol = (name) => Object.prototype.hasOwnProperty.call(PROTOCOLS, name);
