# Squeal-risk assessment from the linear stability (complex eigenvalue)
# analysis of the brake model at the current operating point
# (sliding speed, brake force). SI units throughout.

uint8 LEVEL_OK=0               # stable, margins comfortable [-]
uint8 LEVEL_WARN=1             # stable or weakly unstable, close to the Hopf point [-]
uint8 LEVEL_SQUEAL=2           # mode-coupling instability: squeal expected [-]
uint8 LEVEL_STALE=3            # inputs too old to assess [-]

std_msgs/Header header         # stamp = time of the operating point assessed [s]; frame_id unused
bool squeal                    # true if squeal is predicted (level == LEVEL_SQUEAL) [-]
uint8 level                    # one of the LEVEL_* constants [-]
float64 max_real_part          # [1/s] largest Re(lambda) of the linearisation at the operating point
float64 min_damping_ratio      # [-]
float64 squeal_freq_hz         # predicted squeal frequency [Hz]
float64 hopf_margin            # mu0 - mu [-], positive = below the Hopf point
float64 speed_margin           # sliding speed minus critical speed [m/s], positive = above (safe side)
float64 sliding_speed          # [m/s]
float64 brake_force            # [N]
string reason                  # human-readable explanation of the level [-]

# Per mode of the bank (one entry per mode, in bank order; a single-mode model has
# one entry equal to the fields above). The fields above are those of the most
# unstable mode: the highest level, among equal levels the largest max real part;
# level = that highest level, squeal = any mode squeals.
string[] mode_names            # mode names of the bank [-]
uint8[] mode_level             # each mode's LEVEL_* (hysteresis per mode) [-]
bool[] mode_squeal             # each mode's squeal flag [-]
float64[] mode_freq_hz         # each mode's predicted squeal frequency [Hz]
float64[] mode_max_real_part   # each mode's largest Re(lambda) [1/s]
float64[] mode_hopf_margin     # each mode's mu0 - mu [-]
float64[] mode_critical_speed  # each mode's critical sliding speed (growth = squeal_on) [m/s]
