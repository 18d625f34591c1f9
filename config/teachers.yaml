# The teacher profiles of the critique study (lfd_experiment/methods.py): each one a named set
# of the teacher's rules (lfd_sim/teacher.py; parameters of the teacher section of
# config/lfd.yaml). `experiment run --teacher NAME`, `experiment compare --teachers NAME ...`.
default:
  about: >-
    The project's teacher, config/lfd.yaml as it is: turn towards the ball leading its bearing
    drift (k_phi 3, k_phi_dot 1), drive at v_max cos^2(phi) min(1, d / 0.5) while |phi| < 1.2.
  rules: {}
pursuit:
  about: >-
    A paper-like teacher ("a set of simple rules to adjust rotational and translational speed",
    "not optimal", 62 % on I_test; section 5.4), written down before any run: a pursuit that
    does not lead the ball (k_phi_dot 0). The first form, the default teacher without its lead
    term (k_phi 3, phi_drive 1.2, d_slow 0.5), intercepted 81.0 % of I_test (seeds 1-5), far
    above the paper's 55-65 %. Of the variants fixed with it beforehand (turn gently and slow
    down from 1.5 m: 49.0 %; turn hard and drive only within 0.6 rad: 82.0 %; drive within
    1.57 rad and slow from 0.25 m: 81.0 %), the one nearest the paper's teacher, by its own
    success alone and never by a learner's, was chosen once: this one, 49.0 %, 6 points under
    the band.
  rules: {k_phi: 2.0, k_phi_dot: 0.0, phi_drive: 1.57, d_slow: 1.5}
