# State of the two-degree-of-freedom brake model (disc torsion X, pad normal Y)
# at header.stamp, plus a summary of the pad normal velocity Ydot over the
# most recent window of length window_s. SI units throughout.

std_msgs/Header header         # stamp = simulated time of the state [s]; frame_id unused
float64 x                      # X: disc torsional displacement [m]
float64 y                      # Y: pad normal displacement [m]
float64 x_dot                  # Xdot: disc torsional velocity [m/s]
float64 y_dot                  # Ydot: pad normal velocity [m/s]
float64 friction_coefficient   # mu at the current sliding speed [-]
float64 sliding_speed          # disc sliding speed v [m/s]
float64 brake_force            # F_brake [N]
float64 window_s               # length of the summary window [s]
float64 y_dot_peak             # peak |Ydot| over the window [m/s]
float64 y_dot_rms              # RMS of Ydot over the window [m/s]
float64 dominant_freq_hz       # dominant frequency of Ydot over the window [Hz]

# Per mode of the bank (one entry per mode, in bank order as in SquealRisk.mode_names).
# The scalar fields above are the sums over modes (the pad's velocity as a modal
# superposition; x, y, x_dot likewise) and the window summary of that sum; with one
# mode they are that mode's values. friction_coefficient is the first mode's.
float64[] mode_y_dot           # each mode's pad normal velocity Ydot [m/s]
float64[] mode_y_dot_peak      # each mode's peak |Ydot| over the window [m/s]
float64[] mode_dominant_freq_hz  # each mode's dominant frequency of Ydot over the window [Hz]
