# One delivery of (part of) a peer's trajectory over the simulated radio link
# source_robot_id -> destination_robot_id, published by the relay on
# /<destination>/peer_trajectories.
#
# On first contact the relay sends the whole trajectory (full = true,
# segment.first_index = 0); afterwards only points the destination has not
# been sent yet. Receivers reassemble by segment.first_index, so duplicates,
# reordering and gaps are harmless.

std_msgs/Header header        # frame_id: "map"; stamp: relay send time
string source_robot_id        # robot whose trajectory this is, e.g. "robot2"
string destination_robot_id   # robot this update is delivered to, e.g. "robot1"
uint64 sequence               # per-link message counter, +1 per message sent (dropped ones included); starts at the
                              # relay's start time in microseconds, so it keeps increasing across relay restarts
uint32 total_points           # length of the source's full trajectory when this update was sent
bool full                     # true when segment carries the whole trajectory from index 0
Trajectory segment            # the points carried; segment.robot_id == source_robot_id
