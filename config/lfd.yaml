# Parameters of every node of the lfd graph, in the ROS 2 Jazzy parameter file format:
#   <node>/simulator --ros-args --params-file config/lfd.yaml
# `/**` holds what all nodes share; each node's own section follows. The headless experiment
# reads this same file (lfd_learner/parameter_file.py), so both runs use the same numbers.
# Once a node runs, `ros2 param set` changes only enabled, kappa, cap, the teacher's rules,
# cmd_timeout, learner_timeout and decision_wait (checked, and applied from the next step,
# critique or command); every other parameter is read-only (lfd_learner/parameters.py).
/**:
  ros__parameters:
    # Control rate (Hz): one control step every 1/control_rate s. The paper does not give it.
    # 25 Hz (dt = 0.04 s, exact in nanoseconds) makes the paper's typical critique chunk of
    # 20-30 points about a second of a 2-3 s execution, the scale of Fig. 6's loop.
    control_rate: 25.0
    # Table 1: acceleration and velocity constraints of the SegwayRMP-style base.
    v_max: 2.0          # m/s
    omega_max: 3.0      # rad/s
    v_dot_max: 3.0      # m/s^2
    omega_dot_max: 7.0  # rad/s^2
    # geometry_msgs/TwistStamped on cmd_vel instead of Twist, for every node (ros2_control's
    # diff_drive_controller takes TwistStamped in Jazzy). The experiment sets it true: the
    # stamp tells which step a command answers, which makes lockstep runs deterministic.
    stamped_cmd: false
    # The teacher and the learner refuse, like a NaN, odometry and ball positions farther than
    # this (m) from the odometry origin, with a zero command: no base doing this task drives a
    # kilometre from where its odometry started, so such a position is broken odometry or
    # tracking (and near 1e154 the lookup's squared distances overflow). Not from the paper.
    position_limit: 1000.0
    # s: a request to the teacher's or the learner's services (~/enable, and the learner's
    # ~/apply_critique, ~/approve, ~/demonstrate) that arrives later than this after it was sent
    # is dropped (its DDS lifespan). Across a network partition DDS resends a lost request when
    # the link returns; its caller gave up on it and told the person it failed, so it must not
    # be carried out then (a late enable would make the robot drive). At most its callers'
    # timeouts: the critic's learner_timeout (5 s), the page's call_timeout, teach's; needs the
    # robot's and the workstation's clocks to agree to well within it (README, "On a robot").
    request_lifespan: 5.0

simulator:
  ros__parameters:
    # Eq. 7: the ball's velocity decays by alpha once per control step (section 5.4: 0.99).
    alpha: 0.99
    # Section 5.4: ball speeds stay below 2.5 m/s (initial conditions faster than this are refused).
    ball_speed_max: 2.5
    # The 5 m x 10 m world with the robot at (0, 0) facing +x: x in [0, 5], y in [-5, 5]. The
    # paper's "flip x and omega" symmetry does not fit a robot facing +x; the mirror here is
    # y -> -y, omega -> -omega (see lfd_sim/world.py). Robot and ball must stay inside.
    x_min: 0.0
    x_max: 5.0
    y_min: -5.0
    y_max: 5.0
    # Section 5.3: success when the robot-ball distance falls below this (m). Not given in the
    # paper; 0.3 m is about the reach of a SegwayRMP's front (half its 0.6 m width).
    success_distance: 0.3
    # Failure when the episode lasts this long (s). Not given; the paper's executions average
    # 2-3 s, so 6 s leaves any interception that is at all timely room to happen.
    time_limit: 6.0
    # The stored initial-condition sets (section 5.4), generated once from a seed.
    initial_conditions: initial_conditions.csv  # relative to this file, as every path in it
    # realtime: step on the wall clock at control_rate. lockstep: publish /clock (sim time)
    # and step as soon as the command for the current step has arrived (or lockstep_timeout).
    clock_mode: realtime
    lockstep_timeout: 1.0  # s of wall time to wait for a command in lockstep
    # Like a base driver's watchdog: the command is dropped (the robot stops) when no new one
    # has arrived for this long (s of the node's clock).
    cmd_timeout: 0.5
    # Sim time (s) that passes between one episode's end and the next one's start, so that no
    # node can mistake the new episode's first step for the continuation of the last one.
    reset_gap: 1.0
    odom_frame: odom
    base_frame: base_link

teacher:
  ros__parameters:
    # The teacher stands in for a person with a teleop: it sends the command its rules want and
    # the base keeps it within Table 1 (the simulator does; the robot moves exactly as with
    # commands limited by the teacher), so a demonstration records what the teacher wanted.
    # true: the teacher sends commands within the limits itself.
    limit_commands: false
    # train: demonstrations for the learner; teacher: the teacher's own evaluation.
    drive_phases: [train, teacher]
    # The demonstrator's rules (lfd_sim/teacher.py); chosen by hand, not tuned to the paper.
    k_phi: 3.0       # rad/s per rad of ball bearing
    k_phi_dot: 1.0   # s: rad/s per rad/s of bearing drift
    phi_drive: 1.2   # rad: beyond this bearing, turn in place
    d_slow: 0.5      # m: slow down within this distance of the ball

learner:
  ros__parameters:
    # Where M is kept; loaded at start, saved after every demonstration and critique.
    memory_file: ~/.ros/lfd/memory.npz
    # grouped: section 5.1's two lookups, (phi, phi_dot, theta_dot) -> delta omega_cmd and
    # (d, d_dot, dr_dot) -> delta v_cmd. joint: one lookup over all six for both.
    lookup: grouped
    # Eq. 3: m += min(cap, kappa / D) for the datapoint used at a bad step (section 5.4).
    kappa: 0.1
    cap: 1.0
    # Options beyond the paper (lfd_learner/policy.py); these values are the paper's learner,
    # and the study's methods (config/methods.yaml) set others.
    # actions: delta, section 5.1's 1-step differences of the commands; command, the command the
    # demonstrator sent (a person's teleop and the teacher node send it before the base limits).
    actions: delta
    # The grouped lookup's inputs for each action (observation names of section 5.1), and how
    # each group chooses: nearest, the paper's 1-NN (neighbours 1); local_linear, a locally
    # weighted linear fit over that many nearest datapoints under the same scaled distance.
    omega_inputs: [phi, phi_dot, theta_dot]
    omega_model: nearest
    omega_neighbours: 1
    v_inputs: [d, d_dot, dr_dot]
    v_model: nearest
    v_neighbours: 1
    # How an advice operator in a critique is taken (lfd_learner/learner.py): credit, on the
    # datapoints whose actions were executed at its steps, as Eq. 3 credits a bad label;
    # execute, as A-OPI does, executed at the same steps of the next execution and the steps so
    # executed added as datapoints.
    operator_update: credit
    drive_phases: [critique, test]
    record_phases: [train]
    # Executions whose traces are kept for critique.
    traces_kept: 500
    # s of wall time to wait, after a demonstration's end, for commands still under way;
    # with stamped commands the demonstration is complete as soon as every step has its own.
    demonstration_grace: 1.0
    # A person reacts late: the steps of a demonstration before its first non-zero command
    # (the robot at rest while the ball moves) are left out, or they teach the learner to stay
    # at rest. Not in the paper, whose teacher the simulator started; the rule-based teacher
    # commands from its first step, so its demonstrations are unchanged.
    demonstration_from_first_command: true

critic:
  ros__parameters:
    # Episodes the critic keeps for critique, the most recent ones (the learner keeps the
    # decision traces of its last 500 drives, traces_kept, so older ones could not be applied).
    max_episodes: 500
    # Phases the learner drives: an episode of these is complete (can be critiqued) with the
    # learner's decision for every step, or decision_wait s after its END and its last
    # decision: steps the learner did not take (stale inputs on a loaded machine) or whose
    # decisions were lost never come. Such an episode is critiqued on the steps that have a
    # decision, and the answer names the gaps. 2 s is far beyond a lockstep run's delivery.
    decision_phases: [critique, test]
    decision_wait: 2.0
    # Phases whose complete episodes are published on lfd/episode_record: the executions a
    # teacher critiques. Every phase's would add the recording of test blocks (a hundred
    # episodes back to back) to the critic's and the recorder's process, whose recorder then
    # fell behind its queue_depth in the paper's protocol.
    publish_phases: [critique]
    # Depth of the odom, ball and lfd/decision subscriptions (reliable): a backlog of this many
    # messages per topic is held while the critic is busy. Fast DDS keeps at most 5000 samples
    # per reader by default, so a deeper queue buys nothing.
    queue_depth: 5000
    # s of wall time between takes of the odom, ball and decision messages waiting: one
    # wake-up takes a batch instead of one message (a take before each answer keeps answers
    # current); the queues above hold seconds of a lockstep run.
    take_period: 0.005
    # The learner's service that applies per-step labels to its memory (paper Eq. 3).
    learner_service: /learner/apply_critique
    # Seconds to wait for the learner (its service to appear and its answer); a critique it did
    # not answer in time is refused and not logged. At least the learner's request_lifespan.
    learner_timeout: 5.0
    # Every accepted critique is appended here (JSON Lines, lfd_critic/critique_log.py).
    critique_log: ~/.ros/lfd/critiques.jsonl
    # The complete episodes, with their critique labels, are kept here (one file each, the most
    # recent max_episodes; lfd_critic/episode_archive.py), so that a critic restarted after a
    # crash still serves them and takes their critique while the learner holds their traces.
    # Empty: not kept.
    episode_dir: ~/.ros/lfd/episodes

# The critique page (lfd_critic/page_node.py): a person's browser critique, demonstration marks
# and stop button, through the critic's and learner's interfaces only.
page:
  ros__parameters:
    # 127.0.0.1 serves this machine only; for a person next to the robot on another device, set
    # 0.0.0.0 (the page has no authentication: use it on a network you trust).
    host: 127.0.0.1
    port: 8080
    critic: /critic
    learner: /learner
    # s between looks at the critic's episodes: how late a new episode shows on the page.
    poll_period: 0.5
    # s to wait for an answer; a critique waits for the critic, which waits for the learner
    # (its learner_timeout, 5 s).
    call_timeout: 15.0
    # Calls to the graph under way at once; beyond, requests are refused (429), so a flood of
    # requests cannot pile up calls on the critic or learner.
    max_calls: 8
    # The file whose simulator section gives the world drawn (bounds, interception distance).
    world_parameters: lfd.yaml

# The scene for Foxglove or RViz (lfd_critic/scene_node.py, config/foxglove_layout.json).
scene:
  ros__parameters:
    # Poses kept per trail outside episodes (20 s at 25 Hz); within one, from its start.
    trail_length: 500
    # Hz of steady time: a view needs no more, and a lockstep run is not slowed by it.
    publish_rate: 10.0
    critic: /critic
    world_parameters: lfd.yaml

# The automated critic's thresholds (lfd_critic/auto_critic.py explains each rule). No node has
# this name: `teach auto` and the headless experiment read the section from this file.
# Step counts are control steps (25 Hz: 0.04 s each).
auto_critic:
  ros__parameters:
    # Section 4.2: the teacher flagged chunks of typically 20-30 points; a rule that finds an
    # onset flags this many steps from it.
    chunk_steps: 25
    # Blame the decisions this many steps before where a problem shows: a command moves the
    # robot only from the step after next (lfd_sim/dynamics.py).
    lead_steps: 1
    # Growing distance: at least this many consecutive steps of growth, by growth_min m in all,
    # while the ball is still reachable.
    growth_steps: 10
    growth_min: 0.1
    # Loop: the heading turns one way by this much (rad; 270 degrees: a direct interception
    # turns at most about 180), widened while it turns faster than loop_turn_rate (rad/s).
    loop_turn: 4.71238898038469
    loop_turn_rate: 1.0
    # Stall: neither driving (below stall_speed m/s) nor turning (below stall_turn_rate rad/s)
    # for this many steps (about 0.5 s).
    stall_steps: 13
    stall_speed: 0.05
    stall_turn_rate: 0.1
    # Heading out of bounds: for bounds_steps consecutive steps, the robot would leave the bounds
    # within bounds_horizon s at its speed, with the ball farther away than the bounds ahead.
    bounds_horizon: 0.75
    bounds_steps: 3
    # The caller gives up on an initial condition after this many repeats (section 6.4: the
    # teacher asked for 2.61 on average).
    max_repeats: 5
    # Advice (beyond the paper; lfd_critic/auto_critic.py): operators the critic may attach to
    # what it flags, as name:strength (lfd_learner/operators.py); empty, the paper's critique.
    # It predicts the repeat under each (with the learner's own memory, in the pure world) and
    # attaches the one that intercepts soonest, over the whole execution (execution) or the
    # flagged ranges (flagged).
    operators: []
    operator_over: execution
    # With operators: advise an execution it is satisfied with too, when an operator over the
    # whole of it is predicted to intercept this fraction of its duration sooner (the paper's
    # teacher critiqued successes for efficiency, section 6.4); 0, never.
    advise_successes: 0.0
    # Approve an execution it is satisfied with after a critique into the learner's memory.
    approve: false

# The oracle of the critique study (lfd_sim/oracle.py): an interception controller that knows
# the ball's true position and velocity, reported only as the headroom above the teacher. No
# node has this name: `experiment compare` reads the section from this file. Its two gains were
# chosen on the stored I_train (seed 2007), never on I_test: of k_turn 1.5-20 and turn_in_place
# 0.4-3.2, k_turn 3-4 with any turn_in_place from 1.2 intercepted most (121 of 127).
oracle:
  ros__parameters:
    k_turn: 4.0         # rad/s per rad of heading error to the predicted interception point
    turn_in_place: 1.57 # rad: beyond this heading error, turn without driving
