# One agent's social force ellipse (cobench.socialforce.Ellipse): where its hand has been in
# the last window, and where it is heading. In the table plane (dims = 2, x and y of the
# world frame) unless dims says otherwise; the vectors have dims values.

std_msgs/Header header      # stamp: when the ellipse was evaluated; frame_id: world
string agent                # whose ellipse, e.g. "human"
bool valid                  # false: too few hand samples in the window, no ellipse (the
                            # vectors are then empty and the numbers 0)
uint8 dims                  # spatial dimensions: 2 (table plane) or 3
float64[] center            # where the force is magnitude (m)
float64[] axes              # semi-axis lengths (m), largest first
float64[] rotation          # dims x dims, row-major: orthonormal columns, axes[i] along column i
float64[] mean              # mean of the windowed hand samples (m)
float64[] latest            # the newest windowed hand sample (m)
string falloff              # linear (1 at the centre to 0 on the boundary) or step
float64 magnitude           # the force at the centre, in [0, 1]
