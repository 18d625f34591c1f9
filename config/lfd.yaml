# Parameters of every node of the lfd graph, in the ROS 2 Jazzy parameter file format:
#   <node>/simulator --ros-args --params-file config/lfd.yaml
# `/**` holds what all nodes share; each node's own section follows. The headless experiment
# reads this same file (lfd_sim/parameter_file.py), so both runs use the same numbers.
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
    initial_conditions: config/initial_conditions.csv
    # realtime: step on the wall clock at control_rate. lockstep: publish /clock (sim time)
    # and step as soon as the command for the current step has arrived (or lockstep_timeout).
    clock_mode: realtime
    lockstep_timeout: 1.0  # s of wall time to wait for a command in lockstep
    # Like a base driver's watchdog: the command is dropped (the robot stops) when no new one
    # has arrived for this long (s of the node's clock).
    cmd_timeout: 0.5
    # geometry_msgs/TwistStamped on cmd_vel instead of Twist (ros2_control's diff_drive_controller
    # in Jazzy takes TwistStamped).
    stamped_cmd: false
    # Sim time (s) that passes between one episode's end and the next one's start, so that no
    # node can mistake the new episode's first step for the continuation of the last one.
    reset_gap: 1.0
    odom_frame: odom
    base_frame: base_link

teacher:
  ros__parameters:
    # The demonstrator's rules (lfd_sim/teacher.py); chosen by hand, not tuned to the paper.
    k_phi: 3.0       # rad/s per rad of ball bearing
    k_phi_dot: 1.0   # s: rad/s per rad/s of bearing drift
    phi_drive: 1.2   # rad: beyond this bearing, turn in place
    d_slow: 0.5      # m: slow down within this distance of the ball
