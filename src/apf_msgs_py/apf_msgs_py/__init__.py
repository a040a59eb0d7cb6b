"""The interface contract of the APF quadrotor graph (docs/design.md §2).

One place for topic names, QoS profiles, frame names and the validated conversions between ROS
messages and the numpy core types. Nodes and tools import from here rather than spelling a topic
name or a QoS setting themselves.
"""
