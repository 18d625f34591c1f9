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
local_linear:
  about: >-
    A learner beyond the paper (lfd_learner/policy.py), with the paper's critique (Eq. 3): the
    turn rate by a locally weighted linear fit over the 30 nearest datapoints in (phi, phi_dot,
    theta_dot), the speed by 1-NN over (phi, d) (both of this simulator's teachers set their speed
    from phi and d; section 5.1's speed group never sees phi), both learning the command the
    teacher sent rather than its 1-step difference. ../shared/notes/critique-research.md measured
    the form (behaviour cloning); k 30 and these inputs were chosen on seeds 1-2 of the lab.
  overrides:
    learner: {actions: command, omega_model: local_linear, omega_neighbours: 30,
              v_inputs: [phi, d]}
advice:
  about: >-
    The local_linear learner with advice operators (A-OPI, Argall et al. 2008) credited like
    Eq. 3: the automated critic attaches to what it flags the operator (lead_more at 1, 2 or 3)
    under which its prediction of the repeat intercepts soonest, over the whole execution; the
    learner gives each datapoint whose action was executed there the operator (its action
    offset by it from then on, operator_update credit); a repeat that then intercepts satisfies
    the critic. Flags without an operator that works go to Eq. 3. A success is advised too when
    an operator is predicted to make it 15 % shorter (the paper's teacher critiqued for
    efficiency); in the lab, on seeds 1-5, 0.8 points of I_test over never doing so.
  overrides:
    learner: {actions: command, omega_model: local_linear, omega_neighbours: 30,
              v_inputs: [phi, d], operator_update: credit}
    auto_critic: {operators: ["lead_more:1", "lead_more:2", "lead_more:3"], operator_over: execution,
                  advise_successes: 0.15}
advice_executed:
  about: >-
    Advice operators as A-OPI takes them (Argall et al. 2008): the local_linear learner executes
    the critic's operator on the repeat over the flagged ranges and adds the steps it executed so
    as datapoints of their own (origin operator); the critique's labels update by Eq. 3.
  overrides:
    learner: {actions: command, omega_model: local_linear, omega_neighbours: 30,
              v_inputs: [phi, d], operator_update: execute}
    auto_critic: {operators: ["lead_more:1", "lead_more:2", "lead_more:3"], operator_over: flagged}
approved:
  about: >-
    The local_linear learner with Eq. 3, and every execution the critic is satisfied with after
    a critique approved into the memory as a trajectory of its own (origin approved).
  overrides:
    learner: {actions: command, omega_model: local_linear, omega_neighbours: 30,
              v_inputs: [phi, d]}
    auto_critic: {approve: true}
advice_paper_learner:
  about: >-
    The paper's learner (grouped 1-NN on delta actions) with the advice method's critic and
    credited operators, the operator's offset taken as u_t - u_(t-1) on the deltas along each
    demonstration: what advice does without the learner options.
  overrides:
    auto_critic: {operators: ["lead_more:1", "lead_more:2", "lead_more:3"], operator_over: execution}
