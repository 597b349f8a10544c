# mean-pose: always answers the mean pose of the map frames. It has no parameters.
{}
