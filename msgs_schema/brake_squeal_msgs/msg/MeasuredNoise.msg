# Measured noise at the rig's microphone over one frame (about 125 ms, a sound level
# meter's "Fast"), SAE J2521 style: the strongest tonal peak in the squeal band, its
# A-weighted level, the 1/3-octave band levels, and the node's prediction at that stamp.
# SI units; levels in dB(A) re 20 uPa.

std_msgs/Header header         # stamp = end of the frame (stamp of its last sample) [s]; frame_id unused
bool squeal                    # level_dba >= threshold_dba [-]
float64 level_dba              # A-weighted level of the strongest tonal peak in the squeal band [dB(A)]
float64 peak_freq_hz           # frequency of that peak [Hz]
float64 overall_dba            # A-weighted level of everything in the squeal band [dB(A)]
float64 threshold_dba          # squeal_threshold_dba in force [dB(A)]
float64 frame_s                # frame length [s]
bool calibrated                # false: no mic_pa_per_full_scale, levels assume 1 Pa per full scale [-]
bool clipped                   # a sample of the frame was at full scale [-]
float64[] band_center_hz       # nominal 1/3-octave band centres, IEC 61260-1 base 10 [Hz]
float64[] band_level_dba       # A-weighted level in each band [dB(A)]
string mode_name               # the bank mode whose predicted frequency matches peak_freq_hz within match_tolerance_pct, or "" [-]
bool predicted_squeal          # the node's squeal flag at header.stamp [-]
float64 predicted_freq_hz      # the node's predicted squeal frequency at header.stamp (NaN: none) [Hz]
