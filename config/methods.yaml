# The methods of the critique study (lfd_experiment/methods.py): each one a named set of
# overrides of config/lfd.yaml, by section (learner, critic, auto_critic, teacher, ...; never
# /**, simulator or oracle, the task every method is measured on). Every parameter a method
# sets must exist in config/lfd.yaml, where its default is the paper's behaviour and its reason
# is given. A new method is a new entry here:
#   experiment run --method NAME [--mode headless]
#   experiment compare --seeds 1 2 3 4 5 --methods paper NAME
paper:
  about: >-
    The paper's learner and critique (sections 4-5): grouped 1-NN over the demonstrations, the
    binary critique of Eq. 3 (m += min(cap, kappa / D), kappa 0.1, cap 1) from the automated
    critic, up to 5 repeats per round. config/lfd.yaml unchanged: what `experiment run`
    reproduces by default.
  overrides: {}
fewer_repeats:
  about: >-
    The paper's method with at most 2 repeats of a critiqued execution instead of 5 (the paper's
    teacher asked for 2.61 on average, section 6.4): repeating until the critic is satisfied can
    undo a success critiqued for its efficiency (README, What critique does here).
  overrides:
    auto_critic: {max_repeats: 2}
joint_lookup:
  about: >-
    The paper's method with one nearest-neighbour lookup over all six observations for both
    actions instead of section 5.1's two groups (README, What critique does here).
  overrides:
    learner: {lookup: joint}
