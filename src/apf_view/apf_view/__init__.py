"""apf_view package: the graph served live to Foxglove (:mod:`apf_view.node`)."""
