"""What the scene draws of a robot: links and plates, their poses, the camera, collision view, ghost, prediction, colour-by.

`robot_view` (a robot's nodes), `publisher` (the poses that moved, batched), `camera`,
`collision_view`, `ghost` and `prediction_view` (the measured and predicted robot of a robot
link), `colour_by` (links coloured by a per-joint value).
"""
