"""What the scene draws of a robot: its links and plates (`robot_view`), the fast pose publishing
(`publisher`), the camera framing (`camera`), the collision view, the ghost and the prediction
of a robot link, and the colour-by maps."""
