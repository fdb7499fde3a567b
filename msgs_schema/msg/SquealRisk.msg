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
