"""What the live view computes, without ROS or Foxglove: the scene's shapes
(:mod:`~apf_view.core.scene`), the time series and cloud layout (:mod:`~apf_view.core.series`),
the node's parameters (:mod:`~apf_view.core.params`)."""
