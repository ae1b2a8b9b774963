"""Readers and writers: task logs (KnowRob OWL), motion logs (tf.json, ROS bags), the episode store."""
