# A 2.5D elevation map (float heights) on a regular grid, GridMap-like.
#
# Layout: row-major with x fastest. Cell (i, j), i along +x (0..width-1) and
# j along +y (0..height-1), is stored at index j * width + i, exactly like
# nav_msgs/OccupancyGrid. Row 0 is the y = origin.y edge of the map.
# The centre of cell (i, j) in header.frame_id is
#   origin.position + ((i + 0.5) * resolution, (j + 0.5) * resolution, 0)
# (origin orientation is identity for every map this project publishes).

std_msgs/Header header        # frame_id: "map"; stamp: time of the newest data fused into this map
float32 resolution            # [m/cell] edge length of one square cell
uint32 width                  # [cells] number of cells along x
uint32 height                 # [cells] number of cells along y
geometry_msgs/Pose origin     # pose of the outer corner of cell (0, 0) in header.frame_id

float32[] data                # [m] height of each cell above the map frame's z = 0; NaN = unknown
float32[] variance            # [m^2] height variance per cell, same layout; empty when not provided
float32[] confidence          # [0..1] confidence per cell (1 = observed), same layout; empty when not provided
