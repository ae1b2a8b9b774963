"""Readers and writers.

Task logs (KnowRob OWL), motion logs (tf.json, ROS bags) and the episode store.
"""
