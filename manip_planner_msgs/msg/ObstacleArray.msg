# Runtime obstacle updates, applied in order: the planner's next plans (and a trajectory
# being replanned during execution) avoid the added obstacles.

std_msgs/Header header   # frame_id of every pose: the base frame (or ""), a link of the robot's URDF (a link
                         # moved by the arm is placed at the latest joint state), the configured world_frame,
                         # or a frame tf2 knows
bool clear               # remove every runtime obstacle before applying the list
Obstacle[] obstacles
