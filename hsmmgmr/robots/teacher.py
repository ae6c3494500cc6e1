"""A simulated teleoperating teacher that records demonstrations with sEMG.

What a demonstration is (paper section III-A): a person guides the robot through the task while
the biceps/triceps sEMG of their arm is recorded; the robot follows the person's commands under
a variable-impedance controller whose stiffness comes from their sEMG. This module replays that
in simulation:

1. **Motion intention.** Per task, 8 Cartesian via-points of the end-effector tip (start, rest,
   pre-contact, touching distance, pressed / pushed, hold, retreat, rest) joined by
   minimum-jerk segments that stop at each via-point (the classic model of human
   point-to-point reaching, Flash & Hogan 1985), with a sideways sweep on the approach (human
   approach paths are curved). Converted to a joint path at 100 Hz by damped-least-squares IK
   (:meth:`hsmmgmr.robots.panda.Panda.ik`) warm-started from the previous sample, keeping the
   hand orientation of the start pose. The intended tip path stops at the object's surface.
2. **Co-contraction intention** (a function of the task state, not of the clock). Biceps and
   triceps activation at 200 Hz: a rest tone (2 % MVC) plus a co-contraction (22 % / 30 % MVC
   button, 25 % / 28 % box) graded with the distance ``d`` of the hand from the contact it is
   heading for (:func:`contact_distance`; box: the face of the box, which moves with the push):
   ``task_cocontraction(d) = minimum_jerk(1 - d / d_onset)``, 0 beyond the onset distance
   ``d_onset`` (3-5 cm, drawn per demo), rising over the last centimetres of the approach,
   held while in contact (``d = 0``) and relaxing with distance on the retreat as it rose on
   the approach, so the same hand position gets the same co-contraction. Nothing depends on
   speed; slow fluctuations (10 % RMS, 1 Hz) are added.
   The activation runs :data:`PREDICTION_LEAD` (0.09 s) ahead of the commanded path: the
   chain that turns EMG into stiffness lags by 0.21 s (:data:`CHAIN_LAG`) and the robot's
   hand lags the command by about 0.12 s (:data:`TRACKING_LAG`), so the stiffness lands at
   the hand position it is meant for. Turned into raw sEMG by
   :func:`hsmmgmr.emg.synth.synthesize_emg`.

   Source of this model of a person: co-contraction rises in anticipation of a contact, timed
   on the predicted contact rather than on the movement's start (D'Andola, Cesqui, Portone,
   Fernandez, Lacquaniti & d'Avella 2013, Front. Comput. Neurosci. 7:107: in ball catching a
   shoulder/elbow muscle synergy is recruited at a fixed time before impact), and it scales
   with the accuracy the end of a reach demands (Gribble, Mullin, Cothros & Mattar 2003,
   J. Neurophysiol. 89:2396-2405: the smaller the target, the more co-contraction, during the
   movement and in the 200 ms after it). Grading it with the distance to the contact is our
   modelling choice: for a self-paced reach to a still object, distance and time to contact
   go together along the path, and the distance makes the co-contraction a property of the
   posture, which is what the paper's method assumes of the demonstrator.
3. **Stiffness.** The robot's joint stiffness at every control tick is computed from that sEMG
   by :class:`hsmmgmr.emg.stiffness.StiffnessMapper` (causal envelope → rest/MVC calibration →
   co-contraction index → c(p) → joint stiffness at the robot's *measured* configuration), the
   same pipeline a learner applies to the recorded file, so the file's ``k`` columns are what
   ``mapper.from_emg`` returns for its EMG and ``q`` columns (tested).
4. **Teleoperation.** :func:`hsmmgmr.robots.rollout.rollout` runs the scene at 1 kHz with the
   impedance controller tracking the teacher's command, issued every 10 ms: the joint path,
   plus the operator's visual correction of slow drift (free motion; button: not while
   pressing), plus a force term ``K^-1 J(q)^T f`` that makes the controller's spring push with
   the intended force ``f`` (button: 1.5 x its operating force, down; box: 0.8 x its sliding
   friction along +y, the path leading the rest of the motion). In a spring-coupled
   teleoperation this is the master arm held past the slave. Joints, velocities, stiffness,
   the measured contact force and the object position are logged at 100 Hz, the EMG at 200 Hz.

Variability between demonstrations (seeded per demonstration index): overall speed ±12 %
(uniform, plus ±5 % per phase), start configuration (±0.03 rad per joint), approach sweep
(2-4 cm), pre-contact height (5-7 cm), aim point (±2 mm), intended force (±15 %), box goal
inside the target (±2 cm), co-contraction level (±15 % per muscle) and onset distance
(3-5 cm from the contact), EMG carrier and fluctuations.

Every demonstration must succeed. If one fails (the button does not trigger, the box misses its
target) the attempt is discarded, as a person would discard a failed demonstration, and it is
repeated with 15 % more co-contraction and (button) 25 % more force or (box) the push lengthened
by the observed miss; ``attempts`` in the file's metadata counts the tries. After
``max_attempts`` a RuntimeError is raised. (With the study's settings, seeds 0 and 1 of the
6 button / 5 box demonstrations, all succeed at the first attempt.)

Calibration recordings (rest and MVC, 5 s each, EMG only) come from the same synthesiser and
are what the stiffness mapping is calibrated with.

This module is the façade of the teacher: the plan (minimum-jerk motion, co-contraction
intention, variation) is :mod:`hsmmgmr.robots.plan`, the teleoperation command
:mod:`hsmmgmr.robots.teleoperation`, the recordings :mod:`hsmmgmr.robots.recording`; their
public names are importable from here.
"""

from __future__ import annotations

from hsmmgmr.robots.plan import (
    APPROACH_DIRECTION,
    CHAIN_LAG,
    COCONTRACTION_LEVEL,
    FLUCTUATION,
    FORCE_MARGIN,
    MUSCLES,
    ONSET_DISTANCE,
    PHASES,
    PREDICTION_LEAD,
    REST_TONE,
    RETREAT_KNOT,
    TOUCH_GAP,
    TOUCH_KNOT,
    TRACKING_LAG,
    DemoPlan,
    Variation,
    cocontraction_profile,
    contact_distance,
    min_jerk_path,
    minimum_jerk,
    nominal_variation,
    smooth_step,
    task_cocontraction,
)
from hsmmgmr.robots.recording import (
    Teacher,
    build_calibration,
    derive_mapping_constants,
    record_calibration,
    record_demonstrations,
)
from hsmmgmr.robots.teleoperation import (
    CORRECTED_AXES,
    CORRECTION_GAIN,
    CORRECTION_LEAK,
    CORRECTION_MAX,
)

__all__ = [
    "APPROACH_DIRECTION",
    "CHAIN_LAG",
    "COCONTRACTION_LEVEL",
    "CORRECTED_AXES",
    "CORRECTION_GAIN",
    "CORRECTION_LEAK",
    "CORRECTION_MAX",
    "FLUCTUATION",
    "FORCE_MARGIN",
    "MUSCLES",
    "ONSET_DISTANCE",
    "PHASES",
    "PREDICTION_LEAD",
    "REST_TONE",
    "RETREAT_KNOT",
    "TOUCH_GAP",
    "TOUCH_KNOT",
    "TRACKING_LAG",
    "DemoPlan",
    "Teacher",
    "Variation",
    "build_calibration",
    "cocontraction_profile",
    "contact_distance",
    "derive_mapping_constants",
    "min_jerk_path",
    "minimum_jerk",
    "nominal_variation",
    "record_calibration",
    "record_demonstrations",
    "smooth_step",
    "task_cocontraction",
]
