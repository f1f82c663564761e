"""Attitude dynamics: the one place where attopt's conventions are stated.

Conventions (obeyed everywhere in attopt; written out in docs/conventions.md)
----------------------------------------------------------------------------
Frames
    ``N`` inertial (ECI); ``B`` body; ``O`` orbit frame (LVLH: z to nadir, y to minus orbit
    normal, x completing the triad); a sensor/actuator frame ``S`` is fixed in ``B`` by ``A_SB``.
Quaternion
    ``q = [q1, q2, q3, q4]``, **scalar last**, Hamilton product, unit norm, the order of the
    course notes and of ``scipy.spatial.transform.Rotation``. ``q = q_BN`` is the orientation of
    ``B`` relative to ``N``: ``Rotation.from_quat(q).as_matrix()`` maps body components to inertial
    ones (``v_N = R v_B``). The attitude matrix ``A_BN = R^T`` maps inertial components to body
    components (``v_B = A_BN v_N``)::

        A_BN = (q4^2 - |qv|^2) I + 2 qv qv^T - 2 q4 [qv x]

Kinematics
    ``w = w_BN`` in ``B`` (rad/s): ``qdot = 0.5 q (x) [w, 0]``.
Tracking error
    ``q_err = q_ref^-1 (x) q``; its vector part is the attitude error in ``B``; ``q`` and ``-q``
    are the same attitude, and the short way is the one with ``q_err4 >= 0``.
MRP
    ``sigma = qv / (1 + q4)``, shadow set ``-sigma/|sigma|^2`` when ``|sigma| > 1``.
Dynamics
    ``H_B = J w + A_w h_w`` (+ other internal momenta);
    ``J wdot = -w x H_B - A_w tau_w + T_ext``, where ``tau_w`` is the motor torque **on the
    wheel** (``hdot_w = tau_w``).
Units
    SI inside the code (m, s, kg, N, N m, A m^2, T, rad, rad/s). Degrees appear only in YAML keys
    that say so (``angle_deg``, ``rate_deg_s``).

Modules
-------
quaternion      numpy implementation (vectorised over leading axes) for simulation and analysis
symbolic        CasADi twins (SX expressions and named ``casadi.Function`` objects)
rigid_body      Euler equations with internal momentum, symbolic and numeric
torques         external torques (gravity gradient, disturbances)
integrators     RK4 (symbolic) and an accurate numeric re-integrator
"""
