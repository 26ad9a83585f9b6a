# One image of a reference map, as stored in a dataset bag on /vpr/reference/image.
#
# Technique nodes build their map from these when their `reference` parameter names a bag.
std_msgs/Header header

# Reference set this image belongs to.
string reference_set

# The image's id within the reference set (0-based, dense).
uint32 reference_id

# The image itself: raw in `image`, or compressed (jpeg, png) in `compressed_image`; the other is empty
# (image.data empty / compressed_image.data empty).
sensor_msgs/Image image
sensor_msgs/CompressedImage compressed_image

# Pose of the place, when the dataset has one (pose_valid false otherwise).
bool pose_valid
geometry_msgs/Pose pose
