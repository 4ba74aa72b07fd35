# One obstacle added, replaced or removed at runtime, by name (a single-primitive
# moveit_msgs/CollisionObject). Poses are in the frame of the enclosing ObstacleArray.

uint8 ADD=0          # add the obstacle, or replace the runtime obstacle of the same name
uint8 REMOVE=1       # remove the runtime obstacle of this name (shape and pose are ignored)

string name          # non-empty, unique among the runtime obstacles
uint8 operation      # ADD or REMOVE
shape_msgs/SolidPrimitive shape  # BOX (dimensions x, y, z: full edge lengths), SPHERE (radius) or
                                 # CYLINDER (height, radius; axis along the shape's z), metres
geometry_msgs/Pose pose          # centre and orientation of the shape; the planner models boxes aligned
                                 # with the base frame's axes and cylinders upright in it, so a box may only
                                 # be turned by multiples of 90 degrees about the base axes and a cylinder's
                                 # axis must stay parallel to the base z axis
